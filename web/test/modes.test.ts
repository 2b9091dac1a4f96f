import { describe, expect, it } from 'vitest';
import { MODE_LABEL, commandAllowed } from '../src/modes';
import { MODES, type CommandName, type Mode } from '../src/protocol';

const COMMANDS: CommandName[] = ['start_palpation', 'teleoperation', 'haptic_feedback', 'stop', 'reset'];

/**
 * The session's mode machine (src/palpa/runtime/mode_machine.cpp), written
 * out as the transitions it accepts: [command, from mode, needs contact].
 */
const ACCEPTED: Array<[CommandName, Mode, boolean]> = [
  ['start_palpation', 'idle', false],
  ['teleoperation', 'palpation', true],
  ['teleoperation', 'haptic_feedback', true],
  ['haptic_feedback', 'palpation', true],
  ['haptic_feedback', 'teleoperation', true],
  ['stop', 'idle', false],
  ['stop', 'palpation', false],
  ['stop', 'teleoperation', false],
  ['stop', 'haptic_feedback', false],
  ['reset', 'safe_stop', false],
];

describe('commandAllowed', () => {
  it('matches the mode machine on every command × mode × contact', () => {
    let n = 0;
    for (const cmd of COMMANDS)
      for (const mode of MODES)
        for (const contact of [false, true]) {
          const rule = ACCEPTED.find(([c, m]) => c === cmd && m === mode);
          const expected = rule !== undefined && (!rule[2] || contact);
          expect(commandAllowed(cmd, mode, contact), `${cmd} in ${mode}, contact ${contact}`).toBe(expected);
          n++;
        }
    expect(n).toBe(50);
  });

  it('spot checks: stop works everywhere but safe stop, only reset leaves safe stop, haptics need contact', () => {
    for (const m of ['idle', 'palpation', 'teleoperation', 'haptic_feedback'] as const) expect(commandAllowed('stop', m, false)).toBe(true);
    expect(commandAllowed('stop', 'safe_stop', true)).toBe(false);
    for (const c of COMMANDS) expect(commandAllowed(c, 'safe_stop', true)).toBe(c === 'reset');
    expect(commandAllowed('haptic_feedback', 'palpation', false)).toBe(false);
    expect(commandAllowed('haptic_feedback', 'palpation', true)).toBe(true);
    expect(commandAllowed('teleoperation', 'teleoperation', true)).toBe(false); // already in it
    expect(commandAllowed('teleoperation', 'idle', true)).toBe(false); // palpation first
    expect(commandAllowed('start_palpation', 'palpation', true)).toBe(false);
  });

  it('a lost haptic device (degraded haptic_lost, latched) refuses teleoperation and haptics; Reset clears a degraded state', () => {
    for (const cmd of ['teleoperation', 'haptic_feedback'] as const) {
      expect(commandAllowed(cmd, 'palpation', true, 'haptic_lost'), cmd).toBe(false);
      expect(commandAllowed(cmd, 'palpation', true, 'haptics_faded'), cmd).toBe(true); // only the haptic loss blocks them
    }
    expect(commandAllowed('reset', 'palpation', true, 'haptic_lost')).toBe(true);
    expect(commandAllowed('reset', 'palpation', true, '')).toBe(false);
    expect(commandAllowed('start_palpation', 'palpation', true, 'haptic_lost')).toBe(false);
  });

  it('labels every mode', () => {
    expect(Object.keys(MODE_LABEL).sort()).toEqual([...MODES].sort());
    expect(MODE_LABEL.safe_stop).toBe('SAFE STOP');
    expect(MODE_LABEL.haptic_feedback).toBe('Haptic feedback');
  });
});
