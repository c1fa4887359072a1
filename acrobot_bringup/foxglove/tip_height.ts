// Tip height of the acrobot from /tf and /tf_static (Foxglove user script, shipped in the layout).
// The pose of `tip` in `base_link` is composed as tf2 does, T(base_link→link1)·T(link1→link2)·
// T(link2→tip), each edge mapping p_child to p_parent = R(q) p_child + t; its z is the tip height.
import { Input } from "./types";

export const inputs = ["/tf", "/tf_static"];
export const output = "/studio_script/tip_height";

type Vec3 = { x: number; y: number; z: number };
type Quat = { x: number; y: number; z: number; w: number };
type Edge = { parent: string; t: Vec3; q: Quat };
type Output = { data: number; tip_x: number };

// child frame -> its latest edge (from /tf and /tf_static)
const edges = new Map<string, Edge>();

// R(q) v = v + 2 w (u × v) + 2 u × (u × v), u = (q.x, q.y, q.z), for a unit quaternion q.
function rotate(q: Quat, v: Vec3): Vec3 {
  const cx = q.y * v.z - q.z * v.y;
  const cy = q.z * v.x - q.x * v.z;
  const cz = q.x * v.y - q.y * v.x;
  const dx = q.y * cz - q.z * cy;
  const dy = q.z * cx - q.x * cz;
  const dz = q.x * cy - q.y * cx;
  return { x: v.x + 2 * (q.w * cx + dx), y: v.y + 2 * (q.w * cy + dy), z: v.z + 2 * (q.w * cz + dz) };
}

// The origin of `frame` in `root`, walking up the tree (undefined until every edge is known).
function originIn(root: string, frame: string): Vec3 | undefined {
  let p: Vec3 = { x: 0, y: 0, z: 0 };
  let f = frame;
  for (let depth = 0; f !== root; depth++) {
    const e = edges.get(f);
    if (e === undefined || depth > 32) {
      return undefined;
    }
    const r = rotate(e.q, p);
    p = { x: r.x + e.t.x, y: r.y + e.t.y, z: r.z + e.t.z };
    f = e.parent;
  }
  return p;
}

export default function script(event: Input<"/tf"> | Input<"/tf_static">): Output | undefined {
  for (const e of event.message.transforms) {
    const tr = e.transform;
    edges.set(e.child_frame_id, { parent: e.header.frame_id, t: tr.translation, q: tr.rotation });
  }
  if (event.topic !== "/tf") {
    return undefined;
  }
  const tip = originIn("base_link", "tip");
  return tip === undefined ? undefined : { data: tip.z, tip_x: tip.x };
}
