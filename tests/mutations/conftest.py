# The mutation check is run on demand (python tests/mutations/run_mutations.py), never collected.
collect_ignore = ["run_mutations.py"]
