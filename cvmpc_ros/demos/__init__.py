"""Collecting demonstrations: the demonstrator in the lockstep simulator, written as episode bags."""
