#!/usr/bin/env bash
# A closed-loop log from `eval --out DIR`: the per-step CSV of a controller driving the
# machine, as the log `identify` and `replay` read. Its rows already follow the log's timing
# (the readings at t_s after the command held over the period that ends there); the log also
# needs the rest state before the first command, which this adds one control period earlier
# (at the first row's angles: the home pose wherever the dead time is a period or more).
#   excavator-rl eval --controller ik --config machines/worn --traj slope_lv1 --out ev
#   scripts/eval_to_log.sh ev/slope_lv1.csv > closed_loop.csv
#   excavator-rl replay --machine m.toml --log closed_loop.csv
set -euo pipefail
awk -F, '
  NR == 1 {
    for (i = 1; i <= NF; i++) col[$i] = i
    n = split("t_s u_swing u_boom u_arm u_bucket q_swing_rad q_boom_rad q_arm_rad q_bucket_rad", names, " ")
    for (k = 1; k <= n; k++) if (!(names[k] in col)) { print FILENAME ": no column " names[k] > "/dev/stderr"; exit 2 }
    print "t_s,u_swing,u_boom,u_arm,u_bucket,q_swing_rad,q_boom_rad,q_arm_rad,q_bucket_rad"
    next
  }
  function q() { return $col["q_swing_rad"] "," $col["q_boom_rad"] "," $col["q_arm_rad"] "," $col["q_bucket_rad"] }
  NR == 2 { t0 = $col["t_s"] }
  NR == 3 { printf "%.12g,0,0,0,0,%s\n", 2 * t0 - $col["t_s"], first }
  NR == 2 { first = q() }
  NR >= 2 { rows[NR] = $col["t_s"] "," $col["u_swing"] "," $col["u_boom"] "," $col["u_arm"] "," $col["u_bucket"] "," q() }
  NR >= 3 { print rows[NR - 1]; delete rows[NR - 1] }
  END { if (NR >= 2) print rows[NR] }
' "${1:?usage: $0 EVAL_STEP_CSV}"
