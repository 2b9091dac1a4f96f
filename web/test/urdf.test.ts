// @vitest-environment happy-dom
import { describe, expect, it } from 'vitest';
import { rotate, translationOf, type Mat4 } from '../src/mat4';
import { UrdfError, chain, forwardKinematics, parseUrdf } from '../src/urdf';

/**
 * A planar 2R arm: joint_1 at x = 1 from the base, joint_2 at x = 1 from
 * link_1, both about z; a fixed tool 0.5 further along x; plus a prismatic
 * side branch (not in the base → tool chain).
 */
const URDF = `<?xml version="1.0"?>
<robot name="planar_2r">
  <link name="base_link"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="tool"/>
  <link name="slider"/>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1"/>
  </joint>
  <joint name="joint_2" type="continuous">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link_2"/>
    <child link="tool"/>
    <origin xyz="0.5 0 0"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="base_link"/>
    <child link="slider"/>
    <origin xyz="0 0 0.2" rpy="0 0 1.5707963267948966"/>
    <axis xyz="1 0 0"/>
  </joint>
</robot>`;

const model = parseUrdf(URDF);
const arm = chain(model, 'base_link', 'tool');

function expectVec(v: readonly number[], w: readonly number[], digits = 12): void {
  expect(v).toHaveLength(w.length);
  v.forEach((x, i) => expect(x).toBeCloseTo(w[i]!, digits));
}
const pos = (m: Mat4) => translationOf(m);

describe('parseUrdf', () => {
  it('reads links and joints with their origin, axis, type and limits', () => {
    expect(model.name).toBe('planar_2r');
    expect(model.links).toEqual(['base_link', 'link_1', 'link_2', 'tool', 'slider']);
    expect(model.joints.map((j) => j.name)).toEqual(['joint_1', 'joint_2', 'tool_joint', 'slide']);
    const [j1, j2, tool, slide] = model.joints;
    expect(j1).toEqual({ name: 'joint_1', type: 'revolute', parent: 'base_link', child: 'link_1', xyz: [1, 0, 0], rpy: [0, 0, 0], axis: [0, 0, 1], lower: -2.5, upper: 2.5 });
    expect(j2!.type).toBe('continuous');
    expect(j2!.rpy).toEqual([0, 0, 0]); // rpy absent
    expect([j2!.lower, j2!.upper]).toEqual([-Math.PI, Math.PI]); // no <limit>
    expect(tool!.axis).toEqual([1, 0, 0]); // URDF default axis
    expect(slide!.rpy[2]).toBeCloseTo(Math.PI / 2, 15);
  });

  it('defaults a missing origin to the identity', () => {
    const m = parseUrdf('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>');
    expect(m.joints[0]!.xyz).toEqual([0, 0, 0]);
    expect(m.joints[0]!.rpy).toEqual([0, 0, 0]);
  });

  it('rejects what it cannot use', () => {
    expect(() => parseUrdf('<robot><link')).toThrow(UrdfError);
    expect(() => parseUrdf('<model name="x"/>')).toThrow(/<robot> root element/);
    const joint = (body: string, type = 'revolute') => `<robot name="r"><joint name="j" type="${type}">${body}</joint></robot>`;
    expect(() => parseUrdf(joint('<parent link="a"/><child link="b"/>', 'floating'))).toThrow(/unsupported type "floating"/);
    expect(() => parseUrdf(joint('<parent link="a"/>'))).toThrow(/needs <parent link> and <child link>/);
    expect(() => parseUrdf(joint('<parent link="a"/><child link="b"/><origin xyz="1 2"/>'))).toThrow(/joint j origin xyz: expected three numbers, got "1 2"/);
    expect(() => parseUrdf(joint('<parent link="a"/><child link="b"/><axis xyz="0 0 z"/>'))).toThrow(/joint j axis/);
  });
});

describe('chain', () => {
  it('lists the joints from base to tip in order, skipping side branches', () => {
    expect(arm.map((j) => j.name)).toEqual(['joint_1', 'joint_2', 'tool_joint']);
    expect(chain(model, 'link_1', 'tool').map((j) => j.name)).toEqual(['joint_2', 'tool_joint']);
    expect(chain(model, 'tool', 'tool')).toEqual([]);
  });
  it('throws when the tip is not below the base, or on a cycle', () => {
    expect(() => chain(model, 'slider', 'tool')).toThrow(/no chain from "slider" to "tool"/);
    expect(() => chain(model, 'base_link', 'nowhere')).toThrow(UrdfError);
    const cyc = parseUrdf(`<robot name="c">
      <joint name="a" type="fixed"><parent link="y"/><child link="x"/></joint>
      <joint name="b" type="fixed"><parent link="x"/><child link="y"/></joint></robot>`);
    expect(() => chain(cyc, 'base', 'x')).toThrow(/cycle/);
  });
});

describe('forwardKinematics (planar 2R, closed form by hand)', () => {
  /** joint_2 at (1 + cos q1, sin q1, 0); tool 0.5 further along the direction q1 + q2. */
  const handTool = (q1: number, q2: number) => [1 + Math.cos(q1) + 0.5 * Math.cos(q1 + q2), Math.sin(q1) + 0.5 * Math.sin(q1 + q2), 0];

  it('q = [0, 0]: everything along x, frames for base and every child', () => {
    const fk = forwardKinematics(arm, [0, 0]);
    expect(fk.frames).toHaveLength(4);
    expect(fk.jointFrames).toHaveLength(3);
    expectVec(pos(fk.frames[0]!), [0, 0, 0]);
    expectVec(pos(fk.frames[1]!), [1, 0, 0]);
    expectVec(pos(fk.frames[2]!), [2, 0, 0]);
    expectVec(pos(fk.frames[3]!), [2.5, 0, 0]);
  });

  it('q = [π/2, 0]: the arm points along y from joint_1', () => {
    const fk = forwardKinematics(arm, [Math.PI / 2, 0]);
    expectVec(pos(fk.frames[1]!), [1, 0, 0]);
    expectVec(pos(fk.frames[2]!), [1, 1, 0]);
    expectVec(pos(fk.frames[3]!), [1, 1.5, 0]);
    expectVec(rotate(fk.frames[3]!, [1, 0, 0]), [0, 1, 0]); // tool x along base y
  });

  it('q = [0, π/2] and [π/2, −π/2]', () => {
    expectVec(pos(forwardKinematics(arm, [0, Math.PI / 2]).frames[3]!), [2, 0.5, 0]);
    const fk = forwardKinematics(arm, [Math.PI / 2, -Math.PI / 2]);
    expectVec(pos(fk.frames[3]!), [1.5, 1, 0]);
    expectVec(rotate(fk.frames[3]!, [1, 0, 0]), [1, 0, 0]);
  });

  it('matches the closed form for many q, tool orientation Rz(q1 + q2)', () => {
    for (let k = 0; k < 25; k++) {
      const q1 = -2.5 + 0.2 * k, q2 = Math.sin(k) * 3;
      const fk = forwardKinematics(arm, [q1, q2]);
      expectVec(pos(fk.frames[3]!), handTool(q1, q2));
      expectVec(rotate(fk.frames[3]!, [1, 0, 0]), [Math.cos(q1 + q2), Math.sin(q1 + q2), 0]);
      expectVec(rotate(fk.frames[3]!, [0, 0, 1]), [0, 0, 1]);
      // each joint frame sits where the joint is, before its own motion
      expectVec(pos(fk.jointFrames[0]!), [1, 0, 0]);
      expectVec(pos(fk.jointFrames[1]!), [1 + Math.cos(q1), Math.sin(q1), 0]);
      expectVec(rotate(fk.jointFrames[1]!, [1, 0, 0]), [Math.cos(q1), Math.sin(q1), 0]);
    }
  });

  it('takes q in the order of hello.robot.joints when given; missing values count as 0', () => {
    const a = 0.7, b = -1.1;
    expectVec(pos(forwardKinematics(arm, [b, a], ['joint_2', 'joint_1']).frames[3]!), handTool(a, b));
    expectVec(pos(forwardKinematics(arm, [a]).frames[3]!), handTool(a, 0));
    expectVec(pos(forwardKinematics(arm, [a, b], ['joint_1']).frames[3]!), handTool(a, 0)); // joint_2 not listed
    expectVec(pos(forwardKinematics(arm, []).frames[3]!), [2.5, 0, 0]);
  });

  it('prismatic: translation along the axis, in the joint frame (rpy yaw π/2 turns x into y)', () => {
    const slide = chain(model, 'base_link', 'slider');
    expectVec(pos(forwardKinematics(slide, [0.3]).frames[1]!), [0, 0.3, 0.2]);
    expectVec(pos(forwardKinematics(slide, [-0.1]).frames[1]!), [0, -0.1, 0.2]);
  });
});
