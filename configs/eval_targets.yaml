# The quality targets that `toch eval` checks (docs/EVAL.md, "Targets"), each one inequality
#
#   <quantity of method's metric, against reference> <op> <threshold>
#
# on a noise set ("*": every set evaluated). Keys of an entry:
#   set        the noise set, or "*"
#   metric     mpjpe_mm, mpvpe_mm, iv_cm3, ciou_pct, pen_mm or accel_mm (docs/EVAL.md, "Metrics")
#   method     the method judged (default stream)
#   reference  the method compared against (default raw; not read for `value`)
#   quantity   value: the method's own value, in the metric's unit;
#              difference: method - reference, in the metric's unit;
#              change_pct: 100 * (method - reference) / reference, percent;
#              ratio: method / reference
#   op         one of <=, <, >=, >
#   threshold  the bound, in the quantity's unit; it is the margin a target allows (-38 with
#              change_pct: at least 38 % below the reference; -10 with >=: at most 10 % below)
#
# The per-set rows are the paper's improvements of TOCH over its noisy input (Zhou et al., ECCV
# 2022, Table 1), made floors for the stream against raw; R-low and R-high, whose raw MPJPE is
# already small, bound the MPJPE instead.
targets:
  - {set: T0.01, metric: mpjpe_mm, quantity: change_pct, op: "<=", threshold: -38}
  - {set: T0.01, metric: iv_cm3, quantity: change_pct, op: "<=", threshold: -28}
  - {set: T0.01, metric: ciou_pct, quantity: ratio, op: ">=", threshold: 8}
  - {set: T0.02, metric: mpjpe_mm, quantity: change_pct, op: "<=", threshold: -60}
  - {set: T0.02, metric: iv_cm3, quantity: change_pct, op: "<=", threshold: 0}
  - {set: T0.02, metric: ciou_pct, quantity: ratio, op: ">=", threshold: 7}
  - {set: R-low, metric: mpjpe_mm, quantity: value, op: "<=", threshold: 10}
  - {set: R-low, metric: iv_cm3, quantity: change_pct, op: "<=", threshold: -19}
  - {set: R-low, metric: ciou_pct, quantity: ratio, op: ">=", threshold: 2.3}
  - {set: R-high, metric: mpjpe_mm, quantity: value, op: "<=", threshold: 10}
  - {set: R-high, metric: iv_cm3, quantity: change_pct, op: "<=", threshold: -24}
  - {set: R-high, metric: ciou_pct, quantity: ratio, op: ">=", threshold: 4.8}
  - {set: B, metric: mpjpe_mm, quantity: change_pct, op: "<=", threshold: -40}
  - {set: B, metric: iv_cm3, quantity: change_pct, op: "<=", threshold: -19}
  - {set: B, metric: ciou_pct, quantity: ratio, op: ">=", threshold: 15}
  # On every set: smoother than the tracker, close to the offline refinement, and better in
  # contact than the One Euro filter alone.
  - {set: "*", metric: accel_mm, quantity: change_pct, op: "<", threshold: 0}
  - {set: "*", metric: ciou_pct, reference: offline, quantity: change_pct, op: ">=", threshold: -10}
  - {set: "*", metric: iv_cm3, reference: offline, quantity: change_pct, op: "<=", threshold: 10}
  - {set: "*", metric: ciou_pct, reference: one_euro, quantity: difference, op: ">", threshold: 0}
  - {set: "*", metric: iv_cm3, reference: one_euro, quantity: difference, op: "<", threshold: 0}
