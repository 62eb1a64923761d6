# A dask-jobqueue cluster for the kit's scale-out (dexavatar.experiments.cluster).
#
#   dexavatar reproduce --scheduler params/cluster.example.yaml
#   make reproduce SCHEDULER=params/cluster.example.yaml
#
# Copy this file, set the queue / account / paths of your site, and pass the copy. The reproduce
# process starts the cluster, submits `jobs` batch jobs (each one Dask worker), points every
# notebook kernel at its scheduler, and closes it at the end. Each fit unit (8 signs under one
# method preset), prior training and sweep configuration is one task; the tasks' results come back
# to the reproduce process, which writes results/, so the workers need the kit installed (the same
# environment.txt) but no shared results folder. A job lost mid-run costs only its tasks.
#
# Everything except `kind` and `jobs` goes to the dask_jobqueue class as keyword arguments (see
# https://jobqueue.dask.org for the full list).

kind: slurm            # slurm | pbs | sge | lsf
jobs: 8                # batch jobs (= Dask workers) to request

# one worker per job, one core per worker: the units are single-threaded (torch pinned to 1 thread)
cores: 1
processes: 1
memory: 4GB            # the open body model + a fit unit need about 1.5 GB
walltime: "02:00:00"
queue: normal          # your partition / queue
# account: my_project
job_script_prologue:
  - "source /path/to/dexavatar/.venv/bin/activate"
  - "export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 DEXAVATAR_THREADS=1"
# PBS users: kind: pbs, and e.g. resource_spec: "select=1:ncpus=1:mem=4GB"
