#!/usr/bin/env bash
# Stop the one-node test SLURM that ci/slurm/start.sh started (same as `start.sh stop`).
exec "$(dirname "${BASH_SOURCE[0]}")/start.sh" stop
