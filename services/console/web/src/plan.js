// Plans as the console forwards them: `msg` (plan_t), `digest`, `status_name`, `report` (the
// planner's PlanReport: {status: {kind, violated?}, report: {residuals: [...], ...}}).

// The joint vector at time t (linear between knots, held at the ends).
export function planAt(m, t) {
  const n = m.t.length;
  if (n === 0) return [];
  if (t <= m.t[0]) return m.q[0];
  if (t >= m.t[n - 1]) return m.q[n - 1];
  let k = 1;
  while (k < n - 1 && m.t[k] < t) k++;
  const t0 = m.t[k - 1];
  const t1 = m.t[k];
  const a = t1 > t0 ? (t - t0) / (t1 - t0) : 1;
  return m.q[k].map((v, j) => m.q[k - 1][j] + a * (v - m.q[k - 1][j]));
}

// One row per constraint (kind, effector, target): its worst residual over the knots, and
// whether every knot satisfied it. Violated rows first.
export function residualRows(report) {
  const res = report?.report?.residuals ?? [];
  const rows = new Map();
  for (const r of res) {
    const key = `${r.constraint}|${r.effector}|${r.target_frame}`;
    const row = rows.get(key) ?? {
      constraint: r.constraint,
      effector: r.effector,
      target: r.target_frame,
      position_m: 0,
      rotation_rad: 0,
      satisfied: true,
    };
    row.position_m = Math.max(row.position_m, r.position_m);
    row.rotation_rad = Math.max(row.rotation_rad, r.rotation_rad);
    row.satisfied = row.satisfied && r.satisfied;
    rows.set(key, row);
  }
  return [...rows.values()].sort((a, b) => Number(a.satisfied) - Number(b.satisfied));
}

// The planner's word on the plan.
export function statusMessage(p) {
  const s = p.report?.status;
  if (!s) return p.status_name;
  if (s.kind === "infeasible" && s.violated?.length) {
    const v = s.violated[0];
    return `infeasible: ${v.constraint} ${v.effector} ${v.target_frame} knot ${v.knot} ${v.position_m.toFixed(4)} m / ${v.rotation_rad.toFixed(4)} rad${s.violated.length > 1 ? ` (+${s.violated.length - 1} more)` : ""}`;
  }
  return s.kind.replace("_", " ");
}
