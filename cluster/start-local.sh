#!/usr/bin/env bash
# Start a Ray head on this machine for VOAR: loopback addresses only, dashboard (and so the Jobs
# API) bound to 127.0.0.1.
#
#   cluster/start-local.sh [NUM_CPUS]        (default: every core)
#
# Settings (environment):
#   VOAR_RAY_DIR          where the head keeps its session, logs and pid file
#                         (default /tmp/voar-ray-$USER); one head per directory
#   VOAR_RAY_PORT         GCS port (default 6379)
#   VOAR_DASHBOARD_PORT   dashboard / Jobs API port (default 8265)
#   VOAR_RAY_CLIENT_PORT  Ray Client port (default 10001)
#   RAY                   the `ray` executable (default: the repository's .venv, else PATH)
# Every other port Ray opens is picked free here, so two heads on one machine (say a test's and
# yours) never collide on a port neither of them named.
#
# On success prints the address to submit to (`export RAY_ADDRESS=...`) and exits 0; the head
# keeps running until cluster/stop-local.sh.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
cpus="${1:-$(nproc)}"
case "$cpus" in
    '' | *[!0-9]*) echo "start-local.sh: NUM_CPUS must be a whole number, got '$cpus'" >&2; exit 2 ;;
esac

if [[ -z "${RAY:-}" ]]; then
    if [[ -x "$root/.venv/bin/ray" ]]; then RAY="$root/.venv/bin/ray"; else RAY="$(command -v ray || true)"; fi
fi
if [[ -z "$RAY" || ! -x "$RAY" ]]; then
    echo "start-local.sh: no 'ray' found: run 'make test' (creates .venv) or pip install 'ray[default]'" >&2
    exit 2
fi
bin="$(dirname "$RAY")"
python="$bin/python"

dir="${VOAR_RAY_DIR:-/tmp/voar-ray-${USER:-$(id -un)}}"
port="${VOAR_RAY_PORT:-6379}"
dashboard_port="${VOAR_DASHBOARD_PORT:-8265}"
client_port="${VOAR_RAY_CLIENT_PORT:-10001}"
mkdir -p "$dir"
pidfile="$dir/head.pid"
if [[ -f "$pidfile" ]] && kill -0 "$(cat "$pidfile")" 2>/dev/null; then
    echo "start-local.sh: a head already runs from $dir (pid $(cat "$pidfile")): stop it with cluster/stop-local.sh" >&2
    exit 2
fi

# Free loopback ports for everything this script does not name (bind port 0, read it back),
# never one of the named ports: a caller that picked those free and let them go (the tests do)
# may be handed one of them again here, and Ray refuses to start on a port given twice.
read -r agent_http agent_grpc metrics runtime_env node_manager object_manager autoscaler_metrics dashboard_metrics < <(
    "$python" -c 'import socket, sys
named = {int(p) for p in sys.argv[1:]}
held, picked = [], []
while len(picked) < 8:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    held.append(s)
    if s.getsockname()[1] not in named:
        picked.append(s.getsockname()[1])
print(*picked)' "$port" "$dashboard_port" "$client_port"
)

# RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 makes Ray use the loopback address as this node's IP
# (as it does on macOS); without it `ray start` turns --node-ip-address=127.0.0.1 into the
# machine's outward address and listens there.  A head started so cannot take worker nodes:
# that is the point of a local head (use cluster.yaml for a cluster).
export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0
export AUTOSCALER_METRIC_PORT="$autoscaler_metrics" DASHBOARD_METRIC_PORT="$dashboard_metrics"
# Job entrypoints run `python -m voar.jobs.entry`: put this Python first on their PATH.
export PATH="$bin:$PATH"

log="$dir/head.log"
# Ray 2.61 and later start with token authentication on and refuse to start without a token:
# make one (in ~/.ray/auth_token, where Ray's clients look) if this account has none yet.
if "$RAY" get-auth-token --help >/dev/null 2>&1; then
    "$RAY" get-auth-token --generate >/dev/null
fi
# --block keeps `ray start` in the foreground as the parent of every Ray process; setsid gives
# them one process group, so stop-local.sh stops exactly this head and nothing else on the machine.
setsid "$RAY" start --head --block \
    --node-ip-address=127.0.0.1 --port="$port" \
    --dashboard-host=127.0.0.1 --dashboard-port="$dashboard_port" \
    --ray-client-server-port="$client_port" \
    --dashboard-agent-listen-port="$agent_http" --dashboard-agent-grpc-port="$agent_grpc" \
    --metrics-export-port="$metrics" --runtime-env-agent-port="$runtime_env" \
    --node-manager-port="$node_manager" --object-manager-port="$object_manager" \
    --num-cpus="$cpus" --temp-dir="$dir/ray" --disable-usage-stats \
    >"$log" 2>&1 </dev/null &
pid=$!
echo "$pid" >"$pidfile"

address="http://127.0.0.1:$dashboard_port"
# Ask the Jobs API until it answers, with Ray's own client (it speaks the dashboard's token
# authentication, which plain HTTP would not), from one Python process: importing Ray takes
# seconds, more than asking does, so it is imported once and not on every try.
# Exit status: 0 answered, 3 the head exited, 4 no Ray client, 1 no answer within 60 s.
set +e
env -u RAY_ADDRESS -u RAY_API_SERVER_ADDRESS "$python" -c '
import os, sys, time
try:
    from ray.job_submission import JobSubmissionClient
except ImportError:
    sys.exit(4)
address, pid = sys.argv[1], int(sys.argv[2])
deadline = time.monotonic() + 60
while time.monotonic() < deadline:
    try:
        os.kill(pid, 0)
    except OSError:
        sys.exit(3)
    try:
        JobSubmissionClient(address)
        sys.exit(0)
    except Exception:
        time.sleep(0.2)
sys.exit(1)' "$address" "$pid" >/dev/null 2>&1
answered=$?
set -e
if [[ "$answered" == 0 ]]; then
    echo "$address" >"$dir/address"
    echo "Ray head running (pid $pid, $cpus CPUs, logs in $dir)."
    echo "export RAY_ADDRESS=$address"
    exit 0
fi
if [[ "$answered" == 4 ]]; then
    echo "start-local.sh: $python cannot import Ray's job client (ray.job_submission): pip install 'ray[default]'" >&2
    exit 2
fi
if ! kill -0 "$pid" 2>/dev/null; then
    echo "start-local.sh: the Ray head exited while starting; its log ($log) ends:" >&2
    tail -n 20 "$log" >&2
    rm -f "$pidfile"
    exit 1
fi
echo "start-local.sh: the Ray head did not answer at $address within 60 s; see $log" >&2
exit 1
