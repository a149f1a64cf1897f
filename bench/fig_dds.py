"""The single-host DDS profile's cost: figure 3's latency with and without it, side by side.

    python bench/fig_dds.py [--quick] [--domain-id N]

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` once per process, so each transport runs in
a process of its own: this script starts itself once per (round, transport), rounds
alternating the transports (a, b, c, a, b, c, ...) so that a change of load hits all of them.
Each child is figure 3 in small (``fig_ros.Targets`` without the what-if: the raw echo and the
installed controller, 1 kHz, reliable depth 10), the driver and the targets on the same
transport:

* ``default``: no profile (ROBOTICS2_DDS=multi_host), Fast DDS's built-in transports
  (UDPv4 on every interface and shared memory);
* ``localhost_only.xml``: share/robotics2_ros/dds/localhost_only.xml (UDPv4 on 127.0.0.1 and
  shared memory), what single-host runs use by default;
* ``loopback UDP only``: the same profile without its shared-memory transport (written to
  the log folder), to show what the shared memory in the profile is worth.

It prints a Markdown table (pooled p50 / p99 per transport and target, and the profile's p50
against the default's); it writes no file.  Nothing is asserted; the target is no p50
regression above 10 % for the controller.
"""

import argparse
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile

BENCH = Path(__file__).resolve().parent
DEFAULT, PROFILE, UDP_ONLY = 'default', 'localhost_only.xml', 'loopback UDP only'
TRANSPORTS = (DEFAULT, PROFILE, UDP_ONLY)
P50_REGRESSION_TARGET = 1.10


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='2 rounds of 3 s (else 4 of 5 s)')
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--child', choices=TRANSPORTS, help=argparse.SUPPRESS)
    parser.add_argument('--seconds', type=float, default=5.0, help=argparse.SUPPRESS)
    parser.add_argument('--log-dir', help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def udp_only_profile(folder: Path) -> Path:
    """Write the installed profile without its shared-memory transport; return the path."""
    from robotics2_ros.tools.processes import LOCALHOST_PROFILE, share_file
    text = share_file(*LOCALHOST_PROFILE).read_text()
    text = re.sub(r'<transport_descriptor>\s*<!--[^>]*-->\s*<transport_id>robotics2_shm'
                  r'</transport_id>.*?</transport_descriptor>', '', text, flags=re.S)
    text = text.replace('<transport_id>robotics2_shm</transport_id>', '')
    assert 'SHM' not in text, 'the profile changed: update udp_only_profile'
    path = folder / 'loopback_udp_only.xml'
    path.write_text(text)
    return path


def transport_env(transport: str, folder: Path) -> dict:
    """Return the environment of one child (and its targets) for ``transport``."""
    from robotics2_ros.tools.processes import LOCALHOST_PROFILE, share_file
    env = dict(os.environ)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env.pop('ROBOTICS2_DDS', None)
    if transport == DEFAULT:
        env['ROBOTICS2_DDS'] = 'multi_host'
    elif transport == PROFILE:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(share_file(*LOCALHOST_PROFILE))
    else:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(udp_only_profile(folder))
    return env


def child(options):
    """One transport: warm up, stream to the echo and the controller; print their latencies."""
    from common import isolate_dds
    isolate_dds(options.domain_id)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    import fig_ros
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    targets = fig_ros.Targets(Path(options.log_dir), what_if=False, hybrid=False)
    out = {}
    try:
        why = targets.start()
        if why:
            raise RuntimeError(why)
        for label in targets.labels:
            targets.stream(label, fig_ros.LATENCY_RATE_HZ, 1.0)  # warm-up
        for label in targets.labels:
            result = targets.stream(label, fig_ros.LATENCY_RATE_HZ, options.seconds)
            out[label] = {'latencies_ms': [x * 1e3 for x in result.latencies],
                          'sent': result.sent, 'dropped': result.dropped}
    finally:
        targets.close()
        rclpy.try_shutdown()
    print('RESULT ' + json.dumps(out), flush=True)
    return 0


def _percentile(values, p):
    from common import percentile
    return percentile(sorted(values), p)


def main(argv=None):
    options = parse_args(sys.argv[1:] if argv is None else argv)
    if options.child:
        return child(options)
    from common import isolate_dds
    domain = isolate_dds(options.domain_id)
    rounds, seconds = (2, 3.0) if options.quick else (4, 5.0)
    folder = Path(tempfile.mkdtemp(prefix='robotics2_bench_dds_'))
    pooled = {t: {} for t in TRANSPORTS}
    for number in range(rounds):
        for transport in TRANSPORTS:
            print(f'[bench] round {number + 1}/{rounds}: {transport}', flush=True)
            log_dir = folder / f'{number}_{TRANSPORTS.index(transport)}'
            log_dir.mkdir()
            done = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), '--child', transport,
                 '--seconds', str(seconds), '--domain-id', str(domain),
                 '--log-dir', str(log_dir)],
                env=transport_env(transport, folder), capture_output=True, text=True,
                cwd=BENCH, timeout=300)
            lines = [ln for ln in done.stdout.splitlines() if ln.startswith('RESULT ')]
            if done.returncode != 0 or not lines:
                print(f'[bench] {transport} failed ({done.returncode}); logs in {log_dir}\n'
                      f'{done.stdout[-1500:]}{done.stderr[-1500:]}', file=sys.stderr)
                return 1
            for label, res in json.loads(lines[-1][len('RESULT '):]).items():
                mine = pooled[transport].setdefault(label, {'lat': [], 'sent': 0, 'dropped': 0})
                mine['lat'] += res['latencies_ms']
                mine['sent'] += res['sent']
                mine['dropped'] += res['dropped']
    print(f'\nLatency at 1 kHz, {rounds} rounds of {seconds:g} s per transport and target, '
          f'ROS_DOMAIN_ID {domain}, load average {os.getloadavg()[0]:.2f}:\n')
    print('| transport | target | p50 [ms] | p99 [ms] | unanswered |')
    print('|---|---|---|---|---|')
    for transport in TRANSPORTS:
        for label, mine in pooled[transport].items():
            print(f'| {transport} | {label} | {_percentile(mine["lat"], 50):.3f} | '
                  f'{_percentile(mine["lat"], 99):.3f} | {mine["dropped"]} of {mine["sent"]} |')
    print()
    for label in pooled[DEFAULT]:
        base = _percentile(pooled[DEFAULT][label]['lat'], 50)
        for transport in (PROFILE, UDP_ONLY):
            ratio = _percentile(pooled[transport][label]['lat'], 50) / base
            met = '' if transport != PROFILE or label != 'controller' else (
                f' (target <= {P50_REGRESSION_TARGET:g}: '
                f'{"met" if ratio <= P50_REGRESSION_TARGET else "MISSED"})')
            print(f'{label}: p50 {transport} / p50 default = {ratio:.3f}{met}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
