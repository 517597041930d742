"""The railmoo design service: HTTP API, browser page and the worker processes of its
job queue (``moo serve``)."""
