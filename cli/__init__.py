"""The click command-line layer of afford-logs; imported by nothing in the library."""
