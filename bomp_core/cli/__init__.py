"""The `bomp` command line: plan, plot and bench."""
