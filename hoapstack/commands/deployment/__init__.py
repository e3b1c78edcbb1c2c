"""Subcommands that work with deployed robots: e-stop, status, certificates, recordings."""
