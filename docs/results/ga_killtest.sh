#!/bin/bash
# SIGKILL + resume at paper scale (P=100, G=1000) on 12 waypoints, against an uninterrupted run.
cd /work/main
PY=/tmp/venv/bin/python
ARGS="--population 100 --generations 1000 --seed 7 --waypoints /tmp/ga_runs/wp12.csv --no-progress"
rm -rf /tmp/ga_runs/K /tmp/ga_runs/U
$PY -m mjx_bird.ga.runner $ARGS --out /tmp/ga_runs/K > /tmp/ga_runs/K.log 2>&1 &
PID=$!
# wait until 5 degrees are checkpointed
while true; do
  sleep 2
  D=$($PY -c "import numpy as np; print(int(np.load('/tmp/ga_runs/K/checkpoint.npz')['degree']))" 2>/dev/null || echo -1)
  if [ "$D" -ge 5 ]; then break; fi
done
kill -9 $PID
wait $PID 2>/dev/null
echo "killed at degree $D (checkpoint)"; ls -la /tmp/ga_runs/K
$PY -c "import numpy as np; print('degree in ckpt after kill', int(np.load('/tmp/ga_runs/K/checkpoint.npz')['degree']))"
$PY -m mjx_bird.ga.runner --resume /tmp/ga_runs/K --no-progress > /tmp/ga_runs/K_resume.log 2>&1
echo "resume rc $?"
$PY -m mjx_bird.ga.runner $ARGS --out /tmp/ga_runs/U > /tmp/ga_runs/U.log 2>&1
echo "uninterrupted rc $?"
cmp /tmp/ga_runs/K/per_degree.csv /tmp/ga_runs/U/per_degree.csv && echo "per_degree.csv identical"
cmp /tmp/ga_runs/K/trajectory.csv /tmp/ga_runs/U/trajectory.csv && echo "trajectory.csv identical"
