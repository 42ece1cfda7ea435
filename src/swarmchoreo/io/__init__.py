"""Reading and writing swarmchoreo's own files: plan directories."""
