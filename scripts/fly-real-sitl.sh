#!/usr/bin/env bash
# fly-real-sitl.sh: fly the Link! linking mission with link-gcs against your own real
# PX4 SITL (SIH) or ArduCopter SITL build. Run with --help for everything it does.
set -euo pipefail

PROG=fly-real-sitl.sh
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/.." && pwd)

usage() {
	cat <<'EOF'
usage: fly-real-sitl.sh --autopilot px4|ardupilot --build DIR [--count N] [--speed X]
                        [--out DIR] [--work DIR] [--home LAT,LON[,ALT]] [--spacing-m M]
                        [--gcs-port PORT] [--param NAME=VALUE ...] [--no-netns]
                        [--link-gcs PATH] [-- LINK-GCS-RUN-OPTIONS ...]

Starts N instances of YOUR real SITL build (nothing is built or downloaded here), flies the
whole Link! mission against them with `link-gcs run`, checks the run's summary.json and exits
with link-gcs's status. Every instance is stopped on exit, on error and on Ctrl-C.

  --autopilot px4|ardupilot
        px4: PX4 SITL with its built-in simulator SIH (model sihsim_quadx, no Gazebo).
        ardupilot: ArduCopter SITL with its built-in physics (--model quad).
  --build DIR
        px4: a PX4 build directory holding bin/px4 and etc/ (build/px4_sitl_default), or
             the PX4-Autopilot tree whose build/px4_sitl_*/ holds exactly one such build.
        ardupilot: the ArduPilot tree where `./waf configure --board sitl && ./waf copter`
             ran (build/sitl/bin/arducopter and Tools/autotest/default_params/copter.parm),
             or its build/sitl directory.
  --count N        vehicles (default 2; PX4 1-10, PX4's own limit per network; ArduCopter 1-64)
  --speed X        simulation speed-up, also given to link-gcs as --speed (default 1).
        ArduCopter: --speedup X (0.1-100). PX4: PX4_SIM_SPEED_FACTOR=X for SIH's lockstep
        (a build whose bin/px4 never reads PX4_SIM_SPEED_FACTOR is refused at X != 1).
  --out DIR        run directory of link-gcs (default runs/real-sitl-AUTOPILOT-N-TIMESTAMP);
                   it must not hold an earlier run
  --work DIR       the instances' working directories, DIR/0 ... DIR/N-1, each with its
                   console.log (and eeprom.bin, logs/ or parameters.bson); default OUT-sitl.
                   Recreated on every run; an existing DIR must be one this script made.
  --home LAT,LON[,ALT]
                   the first vehicle's home (default -35.363261,149.165230,584, ArduPilot's
                   CMAC field). The others are on a grid --spacing-m apart, odd rows shifted
                   a quarter spacing east so no four homes make a square.
  --spacing-m M    distance between neighbouring homes (default 20, 2-1000 m)
  --gcs-port PORT  UDP port link-gcs listens on and the instances send to (default 14550)
  --param NAME=VALUE
                   repeatable: an autopilot parameter set at boot (PX4: PX4_PARAM_NAME env,
                   read by its rcS; ArduCopter: an extra --defaults file). Older PX4 builds
                   need --param COM_RC_IN_MODE=4 --param NAV_RCL_ACT=0 --param NAV_DLL_ACT=0
                   --param COM_RCL_EXCEPT=4 to arm without an RC link.
  --no-netns       run on the machine's own network (default: a private network namespace,
                   `unshare --net`, shared by the instances and link-gcs only, so no other
                   SITL, QGroundControl or ground station on the machine answers, and the
                   ports are free; as non-root also --map-root-user). PX4 instances also get
                   a private /tmp each (unshare --mount) there: PX4 keeps its lock files and
                   sockets in /tmp.
  --link-gcs PATH  the link-gcs to run (default: $LINK_GCS, else this repository's
                   .venv/bin/link-gcs, else link-gcs on PATH)
  -- OPTIONS       anything after -- goes to `link-gcs run` as it is (say --land,
                   --preflight-timeout-s 120, --altitude-m 15, --quiet). With px4 the
                   script adds --phase-timeout-s 900 unless OPTIONS give one: PX4 SIH's
                   estimate wanders near a mate and its phases take minutes.
  -h, --help       this text

The instances, instance i = 0 ... N-1, sysid i+1, in WORK/i:
  px4:       PX4_SIM_MODEL=sihsim_quadx PX4_SIMULATOR=sihsim PX4_HOME_LAT/LON/ALT=home i
             BUILD/bin/px4 -i i -d BUILD/etc      (GCS link 18570+i -> udp 127.0.0.1:PORT)
  ardupilot: BUILD/build/sitl/bin/arducopter -w --model quad --speedup X
             --defaults BUILD/Tools/autotest/default_params/copter.parm -Ii --sysid i+1
             --home LAT,LON,ALT,0 --serial0 udpclient:127.0.0.1:PORT
and then: link-gcs run --count N --connect udpin://0.0.0.0:PORT --speed X --out OUT
          [--phase-timeout-s 900 (px4)] [OPTIONS]

Exit status: link-gcs's (0 linked, 1 failed, 3 partial, 130 interrupted); 1 also when
summary.json is missing or contradicts it, or an instance died before the mission started;
2 for bad arguments (one line on stderr). Examples:
  scripts/fly-real-sitl.sh --autopilot px4 --build ~/PX4-Autopilot --count 4
  scripts/fly-real-sitl.sh --autopilot ardupilot --build ~/ardupilot --count 4 --speed 4
docs/real-sitl.md has the builds this was flown with and what the runs gave.
EOF
}

die2() {
	echo "$PROG: error: $* (see $PROG --help)" >&2
	exit 2
}
say() { echo "$PROG: $*"; }

is_number() { [[ $1 =~ ^[0-9]+([.][0-9]+)?$ || $1 =~ ^[.][0-9]+$ ]]; }
is_signed() { [[ $1 =~ ^-?[0-9]+([.][0-9]+)?$ ]]; }
# in_range X LO HI: LO <= X <= HI as numbers
in_range() { awk -v x="$1" -v lo="$2" -v hi="$3" 'BEGIN { exit !(x + 0 >= lo + 0 && x + 0 <= hi + 0) }'; }

INSIDE=0
if [[ ${1:-} == --in-namespace ]]; then
	INSIDE=1
	shift
fi
ORIG_ARGS=("$@")

AUTOPILOT='' BUILD='' COUNT=2 SPEED=1 OUT='' WORK='' HOME_ARG='-35.363261,149.165230,584'
SPACING=20 PORT=14550 NETNS=1 GCS="${LINK_GCS:-}"
PARAMS=() EXTRA=()
need_value() { [[ $# -ge 2 && -n $2 ]] || die2 "$1 needs a value"; }
while [[ $# -gt 0 ]]; do
	case $1 in
	-h | --help) usage; exit 0 ;;
	--autopilot) need_value "$@"; AUTOPILOT=$2; shift 2 ;;
	--build) need_value "$@"; BUILD=$2; shift 2 ;;
	--count) need_value "$@"; COUNT=$2; shift 2 ;;
	--speed) need_value "$@"; SPEED=$2; shift 2 ;;
	--out) need_value "$@"; OUT=$2; shift 2 ;;
	--work) need_value "$@"; WORK=$2; shift 2 ;;
	--home) need_value "$@"; HOME_ARG=$2; shift 2 ;;
	--spacing-m) need_value "$@"; SPACING=$2; shift 2 ;;
	--gcs-port) need_value "$@"; PORT=$2; shift 2 ;;
	--param) need_value "$@"; PARAMS+=("$2"); shift 2 ;;
	--no-netns) NETNS=0; shift ;;
	--link-gcs) need_value "$@"; GCS=$2; shift 2 ;;
	--) shift; EXTRA=("$@"); break ;;
	*) die2 "unknown argument '$1'" ;;
	esac
done

# ---- arguments: every check before anything starts --------------------------------------
case $AUTOPILOT in
px4 | ardupilot) ;;
'') die2 "--autopilot px4|ardupilot is required" ;;
*) die2 "--autopilot must be px4 or ardupilot, got '$AUTOPILOT'" ;;
esac
[[ -n $BUILD ]] || die2 "--build DIR is required (your $AUTOPILOT SITL build)"
[[ -d $BUILD ]] || die2 "--build $BUILD is not a directory"
BUILD=$(cd "$BUILD" && pwd)
max_count=64
[[ $AUTOPILOT == px4 ]] && max_count=10
{ [[ $COUNT =~ ^[0-9]+$ ]] && in_range "$COUNT" 1 "$max_count"; } ||
	die2 "--count must be a whole number from 1 to $max_count for $AUTOPILOT, got '$COUNT'"
COUNT=$((10#$COUNT))
{ is_number "$SPEED" && in_range "$SPEED" 0.1 100; } || die2 "--speed must be a number from 0.1 to 100, got '$SPEED'"
{ is_number "$SPACING" && in_range "$SPACING" 2 1000; } || die2 "--spacing-m must be a number from 2 to 1000, got '$SPACING'"
{ [[ $PORT =~ ^[0-9]+$ ]] && in_range "$PORT" 1024 65535; } || die2 "--gcs-port must be a port from 1024 to 65535, got '$PORT'"
IFS=, read -r HOME_LAT HOME_LON HOME_ALT HOME_REST <<<"$HOME_ARG"
HOME_ALT=${HOME_ALT:-584}
{ is_signed "$HOME_LAT" && is_signed "$HOME_LON" && is_signed "$HOME_ALT" && [[ -z ${HOME_REST:-} ]] &&
	in_range "$HOME_LAT" -85 85 && in_range "$HOME_LON" -180 180 && in_range "$HOME_ALT" -500 9000; } ||
	die2 "--home must be LAT,LON[,ALT] in degrees and metres (|LAT| <= 85), got '$HOME_ARG'"
for p in "${PARAMS[@]+"${PARAMS[@]}"}"; do
	[[ $p =~ ^[A-Za-z][A-Za-z0-9_]{0,15}=-?[0-9.eE+-]+$ ]] || die2 "--param must be NAME=NUMBER, got '$p'"
done

if [[ $AUTOPILOT == px4 ]]; then
	if [[ -x $BUILD/bin/px4 && -d $BUILD/etc ]]; then
		PX4_BUILD=$BUILD
	else
		shopt -s nullglob
		found=("$BUILD"/build/px4_sitl_*/bin/px4)
		shopt -u nullglob
		[[ ${#found[@]} -eq 1 ]] ||
			die2 "--build $BUILD holds no PX4 SITL build (bin/px4 and etc/, or exactly one build/px4_sitl_*/bin/px4): found ${#found[@]}"
		PX4_BUILD=$(dirname "$(dirname "${found[0]}")")
	fi
	{ [[ -d $PX4_BUILD/etc/init.d-posix/airframes ]] && ls "$PX4_BUILD/etc/init.d-posix/airframes/"*_sihsim_quadx >/dev/null 2>&1; } ||
		die2 "$PX4_BUILD has no sihsim_quadx airframe (a PX4 build without SIH?)"
	if [[ $SPEED != 1 && $SPEED != 1.0 ]] && ! grep -q PX4_SIM_SPEED_FACTOR "$PX4_BUILD/bin/px4" 2>/dev/null; then
		die2 "this PX4 build's SIH runs at 1x only (bin/px4 never reads PX4_SIM_SPEED_FACTOR): use --speed 1"
	fi
else
	if [[ -x $BUILD/build/sitl/bin/arducopter ]]; then
		AP_BIN=$BUILD/build/sitl/bin/arducopter AP_TREE=$BUILD
	elif [[ -x $BUILD/bin/arducopter ]]; then
		AP_BIN=$BUILD/bin/arducopter AP_TREE=$(cd "$BUILD/../.." && pwd)
	else
		die2 "--build $BUILD holds no ArduCopter SITL binary (build/sitl/bin/arducopter): run ./waf configure --board sitl && ./waf copter there"
	fi
	AP_PARM=$AP_TREE/Tools/autotest/default_params/copter.parm
	[[ -f $AP_PARM ]] || die2 "no $AP_PARM beside the ArduCopter binary (give the ArduPilot tree as --build)"
fi

if [[ -z $GCS ]]; then
	if [[ -x $REPO/.venv/bin/link-gcs ]]; then GCS=$REPO/.venv/bin/link-gcs
	elif command -v link-gcs >/dev/null; then GCS=$(command -v link-gcs)
	else die2 "no link-gcs: run 'make test' (or pip install -e .) in $REPO, or give --link-gcs PATH"
	fi
fi
[[ -x $GCS ]] || GCS=$(command -v "$GCS" 2>/dev/null) || die2 "--link-gcs $GCS is not a program"
PY=$(dirname "$GCS")/python
[[ -x $PY ]] || PY=python3

[[ -n $OUT ]] || OUT=runs/real-sitl-$AUTOPILOT-$COUNT-$(date +%Y%m%d-%H%M%S)
mkdir -p "$(dirname "$OUT")" || die2 "cannot make the parent of --out $OUT"
OUT=$(cd "$(dirname "$OUT")" && pwd)/$(basename "$OUT")
[[ -e $OUT && ! -d $OUT ]] && die2 "--out $OUT is not a directory"
if [[ -e $OUT/summary.json && " ${EXTRA[*]+"${EXTRA[*]}"} " != *" --overwrite "* ]]; then
	die2 "--out $OUT holds an earlier run (give another --out, or -- --overwrite)"
fi
[[ -n $WORK ]] || WORK=$OUT-sitl
mkdir -p "$(dirname "$WORK")" || die2 "cannot make the parent of --work $WORK"
WORK=$(cd "$(dirname "$WORK")" && pwd)/$(basename "$WORK")
if [[ -e $WORK && ! -e $WORK/.fly-real-sitl ]] && [[ -n $(ls -A "$WORK" 2>/dev/null) ]]; then
	die2 "--work $WORK exists and is not one of this script's working directories"
fi
if [[ $NETNS == 1 && $AUTOPILOT == px4 ]]; then
	for d in "$PX4_BUILD" "$WORK"; do
		[[ $d == /tmp || $d == /tmp/* ]] &&
			die2 "$d is under /tmp, which each PX4 instance replaces with a private one: put it elsewhere or use --no-netns"
	done
fi

# ---- into the private network namespace ------------------------------------------------
if [[ $NETNS == 1 && $INSIDE == 0 ]]; then
	command -v unshare >/dev/null || die2 "no unshare (util-linux) for the private network namespace: install it or use --no-netns"
	command -v ip >/dev/null || die2 "no ip (iproute2) to bring up the namespace's loopback: install it or use --no-netns"
	ns=(unshare --net)
	[[ $(id -u) -eq 0 ]] || ns+=(--map-root-user)
	"${ns[@]}" true 2>/dev/null ||
		die2 "cannot make a private network namespace ('${ns[*]} true' failed): run as root, allow unprivileged user namespaces, or use --no-netns"
	exec "${ns[@]}" -- "$BASH" "${BASH_SOURCE[0]}" --in-namespace "${ORIG_ARGS[@]+"${ORIG_ARGS[@]}"}"
fi
if [[ $INSIDE == 1 ]]; then
	ip link set lo up
fi

# ---- the instances --------------------------------------------------------------------
PIDS=()
GCS_PID=''
# shellcheck disable=SC2317 # run by the EXIT trap
cleanup() {
	local rc=$? pid alive i
	trap - EXIT INT TERM
	if [[ -n $GCS_PID ]] && kill -0 "$GCS_PID" 2>/dev/null; then
		kill -TERM "$GCS_PID" 2>/dev/null || true
		for _ in $(seq 50); do kill -0 "$GCS_PID" 2>/dev/null || break; sleep 0.1; done
		kill -KILL "$GCS_PID" 2>/dev/null || true
	fi
	for pid in "${PIDS[@]+"${PIDS[@]}"}"; do kill -TERM "$pid" 2>/dev/null || true; done
	for i in $(seq 50); do
		alive=0
		for pid in "${PIDS[@]+"${PIDS[@]}"}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
		[[ $alive == 0 ]] && break
		sleep 0.1
	done
	for pid in "${PIDS[@]+"${PIDS[@]}"}"; do kill -KILL "$pid" 2>/dev/null || true; done
	wait 2>/dev/null || true
	[[ ${#PIDS[@]} -gt 0 ]] && say "stopped ${#PIDS[@]} $AUTOPILOT instance(s); their consoles: $WORK/*/console.log"
	exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# home_of I -> "LAT LON": a grid SPACING apart, odd rows shifted a quarter spacing east
home_of() {
	awk -v i="$1" -v n="$COUNT" -v s="$SPACING" -v lat0="$HOME_LAT" -v lon0="$HOME_LON" 'BEGIN {
		cols = int(sqrt(n)); if (cols * cols < n) cols++
		row = int(i / cols); col = i % cols
		north = row * s; east = col * s + (row % 2) * s / 4
		pi = atan2(0, -1); r = 6378137.0
		printf "%.7f %.7f\n", lat0 + north / r * 180 / pi, lon0 + east / (r * cos(lat0 * pi / 180)) * 180 / pi
	}'
}

rm -rf "$WORK"
mkdir -p "$WORK"
: >"$WORK/.fly-real-sitl"
AP_EXTRA_PARM=''
if [[ $AUTOPILOT == ardupilot && ${#PARAMS[@]} -gt 0 ]]; then
	AP_EXTRA_PARM=$WORK/extra.parm
	for p in "${PARAMS[@]}"; do echo "${p%%=*} ${p#*=}"; done >"$AP_EXTRA_PARM"
fi

for ((i = 0; i < COUNT; i++)); do
	wd=$WORK/$i
	mkdir -p "$wd"
	read -r lat lon < <(home_of "$i")
	if [[ $AUTOPILOT == px4 ]]; then
		envs=(PX4_SIM_MODEL=sihsim_quadx PX4_SIMULATOR=sihsim PX4_HOME_LAT="$lat" PX4_HOME_LON="$lon" PX4_HOME_ALT="$HOME_ALT")
		[[ $SPEED == 1 || $SPEED == 1.0 ]] || envs+=(PX4_SIM_SPEED_FACTOR="$SPEED")
		for p in "${PARAMS[@]+"${PARAMS[@]}"}"; do envs+=("PX4_PARAM_$p"); done
		if [[ $INSIDE == 1 ]]; then
			# each instance its own /tmp: PX4 keeps px4_lock-I and px4-sock-I there
			# shellcheck disable=SC2016 # expanded by sh -c, not here
			(cd "$wd" && exec env "${envs[@]}" setsid unshare --mount -- sh -c \
				'mount -t tmpfs tmpfs /tmp && exec "$0" -i "$1" -d "$2"' \
				"$PX4_BUILD/bin/px4" "$i" "$PX4_BUILD/etc" </dev/null >console.log 2>&1) &
		else
			(cd "$wd" && exec env "${envs[@]}" setsid "$PX4_BUILD/bin/px4" -i "$i" -d "$PX4_BUILD/etc" \
				</dev/null >console.log 2>&1) &
		fi
		desc="px4 -i $i"
	else
		defaults=$AP_PARM${AP_EXTRA_PARM:+,$AP_EXTRA_PARM}
		(cd "$wd" && exec setsid "$AP_BIN" -w --model quad --speedup "$SPEED" --defaults "$defaults" \
			-I"$i" --sysid $((i + 1)) --home "$lat,$lon,$HOME_ALT,0" --serial0 "udpclient:127.0.0.1:$PORT" \
			</dev/null >console.log 2>&1) &
		desc="arducopter -I$i"
	fi
	PIDS+=("$!")
	say "started $desc (sysid $((i + 1)), home $lat,$lon,$HOME_ALT, pid $!) in $wd"
done

sleep 2
for ((i = 0; i < COUNT; i++)); do
	if ! kill -0 "${PIDS[i]}" 2>/dev/null; then
		say "instance $i (sysid $((i + 1))) died at start; the end of $WORK/$i/console.log:" >&2
		tail -n 15 "$WORK/$i/console.log" >&2 || true
		exit 1
	fi
done

# ---- the mission ------------------------------------------------------------------------
cmd=("$GCS" run --count "$COUNT" --connect "udpin://0.0.0.0:$PORT" --speed "$SPEED" --out "$OUT")
# PX4 SIH's own estimate wanders by tens of cm near a mate, so its phases take minutes
# (docs/real-sitl.md): 900 s unless the options after -- say otherwise.
if [[ $AUTOPILOT == px4 && " ${EXTRA[*]+"${EXTRA[*]}"} " != *" --phase-timeout-s "* ]]; then
	cmd+=(--phase-timeout-s 900)
fi
cmd+=("${EXTRA[@]+"${EXTRA[@]}"}")
say "running: ${cmd[*]}"
started=$(date +%s.%N)
# In its own session, so that one Ctrl-C reaches it once (forwarded below) and the
# instances, also in their own sessions, keep flying until it has sent HOLD.
setsid "${cmd[@]}" </dev/null &
GCS_PID=$!
# shellcheck disable=SC2317 # run by the INT/TERM trap
forward() { kill -INT "$GCS_PID" 2>/dev/null || true; }
trap forward INT TERM
rc=0
while :; do
	wait "$GCS_PID" && rc=0 || rc=$?
	kill -0 "$GCS_PID" 2>/dev/null || break # a signal interrupted wait: link-gcs is still holding
done
GCS_PID=''
trap 'exit 130' INT TERM
wall=$(awk -v a="$started" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')

# ---- the verdict --------------------------------------------------------------------------
if [[ ! -f $OUT/summary.json ]]; then
	say "link-gcs exited $rc and wrote no $OUT/summary.json" >&2
	[[ $rc == 0 ]] && rc=1
	exit "$rc"
fi
verdict=$("$PY" - "$OUT/summary.json" "$rc" "$wall" <<'PYEOF'
import json, sys
s = json.load(open(sys.argv[1]))
rc = int(sys.argv[2])
phases = s.get("phases") or []
durations = ", ".join(f"{p.get('duration_s') or 0:.1f}" for p in phases)
sep = s.get("min_nonmate_separation_m")
print(
    f"outcome={s.get('outcome')} linked={str(s.get('linked')).lower()} "
    f"phases={len(phases)}/{s.get('phases_expected')} ({durations} s) "
    f"total_time_s={s.get('total_time_s')} "
    f"min_nonmate_separation_m={'%.2f' % sep if isinstance(sep, (int, float)) else sep} "
    f"collisions={s.get('collisions')} wall_time_s={s.get('wall_time_s')} (script {sys.argv[3]} s)"
)
for r in s.get("reasons") or []:
    print(f"reason: {r}")
expected = {0: "linked", 1: "failed", 3: "partial"}.get(rc)
consistent = (rc != 0 or s.get("linked") is True) and (expected is None or s.get("outcome") == expected)
sys.exit(0 if consistent else 4)
PYEOF
) && consistent=1 || consistent=0
while IFS= read -r line; do say "$line"; done <<<"$verdict"
if [[ $consistent == 0 ]]; then
	say "summary.json does not agree with link-gcs's exit status $rc" >&2
	[[ $rc == 0 ]] && rc=1
fi
say "run directory: $OUT (link-gcs exit $rc)"
exit "$rc"
