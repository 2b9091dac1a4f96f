/**
 * URDF for the 3D view: parse joints (origin, axis, type, limits) with the
 * browser's DOMParser, find the serial chain base_link → tip_link, and run
 * forward kinematics for the live joint vector q:
 *   base_M_child = base_M_parent · origin(xyz, rpy) · motion(axis, q)
 * (revolute/continuous: rotation about axis by q; prismatic: translation
 * along axis by q; fixed: identity).
 */
import { fromAxisAngle, fromTranslation, fromXyzRpy, identity, multiply, type Mat4 } from './mat4';

export type JointType = 'revolute' | 'continuous' | 'prismatic' | 'fixed';

export interface UrdfJoint {
  name: string;
  type: JointType;
  parent: string;
  child: string;
  xyz: [number, number, number];
  rpy: [number, number, number];
  axis: [number, number, number];
  lower: number;
  upper: number;
}

export interface UrdfModel {
  name: string;
  links: string[];
  joints: UrdfJoint[];
}

export class UrdfError extends Error {
  override name = 'UrdfError';
}

function triple(s: string | null, dflt: [number, number, number], where: string): [number, number, number] {
  if (s === null || s.trim() === '') return dflt;
  const v = s.trim().split(/\s+/).map(Number);
  if (v.length !== 3 || v.some((x) => !Number.isFinite(x))) throw new UrdfError(`${where}: expected three numbers, got "${s}"`);
  return v as [number, number, number];
}

export function parseUrdf(text: string, parser: { parseFromString(s: string, type: 'application/xml'): Document } = new DOMParser()): UrdfModel {
  const doc = parser.parseFromString(text, 'application/xml');
  const robot = doc.documentElement;
  if (!robot || robot.nodeName !== 'robot' || doc.getElementsByTagName('parsererror').length > 0)
    throw new UrdfError('URDF: not XML with a <robot> root element');
  const links = Array.from(robot.children).filter((e) => e.nodeName === 'link').map((e) => e.getAttribute('name') ?? '');
  const joints: UrdfJoint[] = [];
  for (const e of Array.from(robot.children).filter((e) => e.nodeName === 'joint')) {
    const name = e.getAttribute('name') ?? '';
    const type = e.getAttribute('type') ?? '';
    if (!['revolute', 'continuous', 'prismatic', 'fixed'].includes(type)) throw new UrdfError(`URDF joint "${name}": unsupported type "${type}"`);
    const child = (tag: string) => Array.from(e.children).find((c) => c.nodeName === tag) ?? null;
    const parent = child('parent')?.getAttribute('link');
    const childLink = child('child')?.getAttribute('link');
    if (!parent || !childLink) throw new UrdfError(`URDF joint "${name}": needs <parent link> and <child link>`);
    const origin = child('origin');
    const limit = child('limit');
    joints.push({
      name,
      type: type as JointType,
      parent,
      child: childLink,
      xyz: triple(origin?.getAttribute('xyz') ?? null, [0, 0, 0], `joint ${name} origin xyz`),
      rpy: triple(origin?.getAttribute('rpy') ?? null, [0, 0, 0], `joint ${name} origin rpy`),
      axis: triple(child('axis')?.getAttribute('xyz') ?? null, [1, 0, 0], `joint ${name} axis`),
      lower: Number(limit?.getAttribute('lower') ?? -Math.PI),
      upper: Number(limit?.getAttribute('upper') ?? Math.PI),
    });
  }
  return { name: robot.getAttribute('name') ?? '', links, joints };
}

/** The joints from base to tip, in order; throws when tip is not below base. */
export function chain(model: UrdfModel, base: string, tip: string): UrdfJoint[] {
  const byChild = new Map(model.joints.map((j) => [j.child, j]));
  const out: UrdfJoint[] = [];
  let link = tip;
  while (link !== base) {
    const j = byChild.get(link);
    if (!j) throw new UrdfError(`URDF: no chain from "${base}" to "${tip}" (link "${link}" has no parent joint)`);
    out.push(j);
    link = j.parent;
    if (out.length > model.joints.length) throw new UrdfError('URDF: the joint graph has a cycle');
  }
  return out.reverse();
}

export interface FkResult {
  /** base_M_link for every link of the chain: [base, child of joint 0, child of joint 1, ...] */
  frames: Mat4[];
  /** base_M_(joint frame) before the joint's motion: where each joint's axis sits */
  jointFrames: Mat4[];
}

/**
 * Forward kinematics along `joints` (from chain()); q holds the movable
 * joints' positions, in the order of `jointNames` (hello.robot.joints) or,
 * if that is empty, in chain order. A missing value counts as 0.
 */
export function forwardKinematics(joints: readonly UrdfJoint[], q: readonly number[], jointNames: readonly string[] = []): FkResult {
  const frames: Mat4[] = [identity()];
  const jointFrames: Mat4[] = [];
  let T = identity();
  let movable = 0;
  for (const j of joints) {
    T = multiply(T, fromXyzRpy(j.xyz, j.rpy));
    jointFrames.push(T);
    if (j.type !== 'fixed') {
      const idx = jointNames.length > 0 ? jointNames.indexOf(j.name) : movable;
      const qi = idx >= 0 ? (q[idx] ?? 0) : 0;
      movable++;
      if (j.type === 'prismatic') T = multiply(T, fromTranslation(j.axis[0] * qi, j.axis[1] * qi, j.axis[2] * qi));
      else T = multiply(T, fromAxisAngle(j.axis, qi));
    }
    frames.push(T);
  }
  return { frames, jointFrames };
}
