"""Command-line tests over every command (the bad-input matrix of issue 14)."""
