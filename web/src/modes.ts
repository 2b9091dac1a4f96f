/**
 * Which mode commands make sense now, mirroring the session's mode machine
 * (src/palpa/runtime/mode_machine.hpp): the buttons are enabled from it, the
 * server decides (and says why when it refuses).
 *   idle ─start─▶ palpation ─teleop─▶ teleoperation ◀─▶ haptic_feedback
 *   (palpation ─haptic─▶ haptic_feedback too; both need contact and a
 *   haptic device that is not lost: degraded `haptic_lost` is latched)
 *   any ─stop─▶ safe_stop ─reset─▶ idle
 *   reset also clears a degraded state outside safe_stop
 */
import type { CommandName, Mode } from './protocol';

export function commandAllowed(cmd: CommandName, mode: Mode, contact: boolean, degraded = ''): boolean {
  switch (cmd) {
    case 'stop':
      return mode !== 'safe_stop';
    case 'reset':
      return mode === 'safe_stop' || degraded !== '';
    case 'start_palpation':
      return mode === 'idle';
    case 'teleoperation':
    case 'haptic_feedback': {
      const target: Mode = cmd;
      return (mode === 'palpation' || mode === 'teleoperation' || mode === 'haptic_feedback') && mode !== target && contact && degraded !== 'haptic_lost';
    }
  }
}

export const MODE_LABEL: Record<Mode, string> = {
  idle: 'Idle',
  palpation: 'Palpation',
  teleoperation: 'Teleoperation',
  haptic_feedback: 'Haptic feedback',
  safe_stop: 'SAFE STOP',
};
