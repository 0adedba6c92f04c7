#!/usr/bin/env bash
# The main job:
#  1. teach: generate teleoperation-like demos for the four C-LEARN tasks, learn the KB, learn a
#     multi-step task from one demo (printed with its learned constraints);
#  1b. the experiments: `apprentice demo` runs the learned tasks on the simulated dual-arm robot,
#     judged by the simulator's physical checks: perfect tracking and a 2 cm RMS tracking error
#     without an operator (sequencer + planner + executor + simulator in lock step, seconds),
#     then the 2 cm error with the scripted shared-autonomy operator on the real stack (every
#     service its own process on udpm in a private network namespace, about 3.5 minutes); JSON
#     tables, PNG charts, MCAP logs and service logs under $DEMO_OUT; DEMO_ATLAS=1 adds the
#     transfer to the balancing atlas (about 3.5 minutes for 10 trials);
#  2. robots: forward kinematics of a shipped robot;
#  3. bus: inside a private network namespace, a Python (reference liblcm) peer and the Rust
#     tools exchange bot_core messages while `apprentice lcm spy` decodes them.
# DEMO_TRIALS (default 10, the paper's) sets the trials per task.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
# every binary: apprentice demo --processes launches the services
cargo build --release -q --bins
A=$PWD/target/release/apprentice
out=${DEMO_OUT:-$(mktemp -d /tmp/apprentice-demo.XXXX)}
echo "== 1. teach (output in $out)"
$A demos generate --task all --n 7 --seed 1 --out "$out/kbdemo"
$A kb learn --demos "$out/kbdemo/kb" --out "$out/kbdemo/kb.json" --seed 1
$A kb learn-task --kb "$out/kbdemo/kb.json" --demo "$out/kbdemo/tasks/extract__000.json" --out "$out/kbdemo/extract.model.json"
$A kb score --dir "$out/kbdemo" --seed 1
echo "== 1b. the C-LEARN experiments (apprentice demo: learn, then sequencer + planner + executor + simulator)"
$A demo --task all --trials "${DEMO_TRIALS:-10}" --out "$out"
$A demo --task all --trials "${DEMO_TRIALS:-10}" --autonomous --tracking-error field:0.02 --out "$out"
echo "== 1c. shared autonomy on the real stack (separate processes on udpm, private namespace)"
$A demo --processes --task all --trials "${DEMO_TRIALS:-10}" --shared --tracking-error field:0.02 --out "$out"
if [ "${DEMO_ATLAS:-0}" = 1 ]; then
  $A demo --robot atlas --task all --trials "${DEMO_TRIALS:-10}" --out "$out"
fi
echo "== 2. robots"
$A robot fk sawyer --frame right_hand --q 0,-1.18,0,2.18,0,0.57,3.3161 --json
echo "== 3. bus (private network namespace, only lo)"
tools/netns-run bash -c "
  $A lcm spy --json --count 3 --duration 10 &
  sleep 0.5
  $A lcm pub EST_ROBOT_STATE bot_core.robot_state_t '{\"utime\": 1, \"num_joints\": 2, \"joint_name\": [\"j1\", \"j2\"], \"joint_position\": [0.1, 0.2], \"joint_velocity\": [0, 0], \"joint_effort\": [0, 0]}'
  $A lcm pub HEARTBEAT apprentice.heartbeat_t '{\"service\": \"demo\", \"state\": 1}'
  .venv/bin/python -c 'import lcm; lcm.LCM().publish(\"FROM_PYTHON\", b\"raw bytes from liblcm\")'
  wait"
