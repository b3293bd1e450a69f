#!/usr/bin/env bash
# Installs the controller and the bridge on the robot's computer: the binaries, the configuration
# under /etc/miqp-walk, the systemd units, a tmpfiles.d rule, and the service user
# (docs/deploying.md walks through it). Run from a checkout after `cargo build --release`, or
# give --bin-dir (e.g. the aarch64 build's directory).
#
#   deploy/install.sh [--dry-run] [--destdir DIR] [--prefix DIR] [--sysconfdir DIR] ...
#
# --dry-run prints every action and changes nothing; --destdir (or DESTDIR=) stages the whole
# tree under DIR and leaves users and systemd alone (for packaging and tests).
# Exit codes: 0 done, 1 a step failed (or not root), 2 usage errors.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/.." && pwd)"

usage() {
    cat <<EOF
usage: deploy/install.sh [options]

  --dry-run               print what would be done, change nothing
  --destdir DIR           stage everything under DIR (default: \$DESTDIR); no user, no systemctl
  --prefix DIR            binaries in DIR/bin, the guide in DIR/share/doc [default: /usr/local]
  --sysconfdir DIR        configuration, units, tmpfiles.d [default: /etc]
  --bin-dir DIR           the built controller and sim-bridge [default: target/release]
  --user NAME             the services' user, a system user created if missing [default: miqp]
  --no-user               neither create nor look up the user (it is managed elsewhere)
  --ipc-prefix P          iceoryx2 prefix of the deployment [default: miqp_walk_]
  --control-cpus LIST     CPUs of the control threads, [runtime] cpu_affinity [default: 2,3]
  --housekeeping-cpus L   CPUs of the controller's other threads, CPUAffinity= [default: 0]
  --bridge-cpus LIST      CPUs of the bridge, CPUAffinity= [default: 1]
  --priority N            SCHED_FIFO priority of the control thread, 1-98 [default: 80]
  --bridge-priority N     SCHED_FIFO priority of the bridge's loop, 1-99 [default: 90]
  -h, --help              this text
EOF
}

die_usage() { echo "install.sh: $*" >&2; echo "(deploy/install.sh --help)" >&2; exit 2; }
die() { echo "install.sh: $*" >&2; exit 1; }

dry=0
manage_user=1
destdir="${DESTDIR:-}"
prefix=/usr/local
sysconfdir=/etc
bindir_src="$repo/target/release"
user=miqp
ipc_prefix=miqp_walk_
control_cpus=2,3
housekeeping_cpus=0
bridge_cpus=1
priority=80
bridge_priority=90

while [ $# -gt 0 ]; do
    opt="$1"
    case "$opt" in
        --dry-run) dry=1; shift; continue ;;
        --no-user) manage_user=0; shift; continue ;;
        -h|--help) usage; exit 0 ;;
        --destdir|--prefix|--sysconfdir|--bin-dir|--user|--ipc-prefix|--control-cpus|\
        --housekeeping-cpus|--bridge-cpus|--priority|--bridge-priority)
            [ $# -ge 2 ] || die_usage "$opt needs a value"
            val="$2"; shift 2 ;;
        *) die_usage "unknown option \`$opt\`" ;;
    esac
    case "$opt" in
        --destdir) destdir="$val" ;;
        --prefix) prefix="$val" ;;
        --sysconfdir) sysconfdir="$val" ;;
        --bin-dir) bindir_src="$val" ;;
        --user) user="$val" ;;
        --ipc-prefix) ipc_prefix="$val" ;;
        --control-cpus) control_cpus="$val" ;;
        --housekeeping-cpus) housekeeping_cpus="$val" ;;
        --bridge-cpus) bridge_cpus="$val" ;;
        --priority) priority="$val" ;;
        --bridge-priority) bridge_priority="$val" ;;
    esac
done

# --- checks of the options -----------------------------------------------------------------
cpu_list_ok() { [[ "$1" =~ ^[0-9]+(,[0-9]+)*$ ]]; }
for pair in "control-cpus:$control_cpus" "housekeeping-cpus:$housekeeping_cpus" \
            "bridge-cpus:$bridge_cpus"; do
    cpu_list_ok "${pair#*:}" || die_usage "--${pair%%:*} \`${pair#*:}\`: a comma-separated list of CPU indices, e.g. 2,3"
done
overlap() { # the CPUs two lists share
    comm -12 <(tr , '\n' <<<"$1" | sort -u) <(tr , '\n' <<<"$2" | sort -u) | paste -sd, -
}
for other in "housekeeping-cpus:$housekeeping_cpus" "bridge-cpus:$bridge_cpus"; do
    shared="$(overlap "$control_cpus" "${other#*:}")"
    [ -z "$shared" ] || die_usage "--control-cpus and --${other%%:*} share CPU(s) $shared: the control threads need theirs alone"
done
int_in() { [[ "$1" =~ ^[0-9]+$ ]] && [ "$1" -ge "$2" ] && [ "$1" -le "$3" ]; }
int_in "$priority" 1 98 || die_usage "--priority \`$priority\`: 1 to 98 (the watchdog runs one above)"
int_in "$bridge_priority" 1 99 || die_usage "--bridge-priority \`$bridge_priority\`: 1 to 99"
[[ "$user" =~ ^[a-z_][a-z0-9_-]*$ ]] || die_usage "--user \`$user\`: not a valid user name"
[[ "$ipc_prefix" =~ ^[A-Za-z0-9_.-]+$ ]] || die_usage "--ipc-prefix \`$ipc_prefix\`: letters, digits, _ . - only"
for p in "$prefix" "$sysconfdir"; do
    [[ "$p" == /* && "$p" != *"|"* ]] || die_usage "\`$p\`: --prefix and --sysconfdir must be absolute paths (without |)"
done
for b in controller sim-bridge; do
    [ -x "$bindir_src/$b" ] || die "$bindir_src/$b is missing: build it first (cargo build --release), or give --bin-dir"
done
if [ "$dry" = 0 ] && [ -z "$destdir" ] && [ "$(id -u)" != 0 ]; then
    die "installing into / needs root (or --dry-run, or --destdir DIR)"
fi

bindir="$prefix/bin"
docdir="$prefix/share/doc/miqp-walk"
confdir="$sysconfdir/miqp-walk"
unitdir="$sysconfdir/systemd/system"
group="$user"
watchdog_priority=$((priority + 1))

# --- actions: printed, and done unless --dry-run ---------------------------------------------
act() {
    if [ "$dry" = 1 ]; then echo "would: $*"; else echo "+ $*"; "$@"; fi
}

# A template with every @NAME@ replaced.
render() {
    sed -e "s|@BINDIR@|$bindir|g" -e "s|@DOCDIR@|$docdir|g" -e "s|@CONFDIR@|$confdir|g" \
        -e "s|@USER@|$user|g" -e "s|@GROUP@|$group|g" -e "s|@IPC_PREFIX@|$ipc_prefix|g" \
        -e "s|@PRIORITY@|$priority|g" -e "s|@WATCHDOG_PRIORITY@|$watchdog_priority|g" \
        -e "s|@BRIDGE_PRIORITY@|$bridge_priority|g" \
        -e "s|@CONTROL_CPUS_TOML@|${control_cpus//,/, }|g" \
        -e "s|@HOUSEKEEPING_CPUS@|${housekeeping_cpus//,/ }|g" \
        -e "s|@BRIDGE_CPUS@|${bridge_cpus//,/ }|g" "$1"
}

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT

# Installs $1 as $2 (mode $3), overwriting: files of ours (binaries, units).
put() { act install -D -m "$3" "$1" "$destdir$2"; }

# Installs $1 as $2 (mode 0644) unless the site changed the one there: then the new one goes
# next to it as $2.dist and the site's file stays.
put_conf() {
    local dest="$destdir$2"
    if [ -e "$dest" ] && ! cmp -s "$1" "$dest"; then
        echo "note: keeping the changed $2; the new one is $2.dist"
        act install -D -m 0644 "$1" "$dest.dist"
    elif [ -e "$dest" ]; then
        echo "unchanged: $2"
    else
        act install -D -m 0644 "$1" "$dest"
    fi
}

# Renders template $1 and installs it with put_conf ($3 = conf) or put ($3 = ours) as $2.
put_rendered() {
    local out
    out="$stage/$(basename "$2")"
    render "$1" >"$out"
    if [ "$3" = conf ]; then put_conf "$out" "$2"; else put "$out" "$2" 0644; fi
}

# --- the user ---------------------------------------------------------------------------------
sys_uid_max="$(awk '$1 == "SYS_UID_MAX" { v = $2 } END { print v ? v : 999 }' /etc/login.defs 2>/dev/null || echo 999)"
login_user=0
if [ "$manage_user" = 0 ]; then
    echo "note: --no-user: the units run as $user, which must exist (a system user)"
elif [ -n "$destdir" ]; then
    echo "note: staging under $destdir: create the user on the target: useradd --system --user-group --home-dir /var/lib/miqp-walk --no-create-home --shell /usr/sbin/nologin $user"
elif uid="$(id -u "$user" 2>/dev/null)"; then
    echo "user $user exists (uid $uid)"
    [ "$uid" -le "$sys_uid_max" ] || login_user=1
else
    act useradd --system --user-group --home-dir /var/lib/miqp-walk --no-create-home \
        --shell /usr/sbin/nologin "$user"
fi

# --- binaries, configuration, units -------------------------------------------------------------
for b in controller sim-bridge; do
    put "$bindir_src/$b" "$bindir/$b" 0755
done
for f in "$repo"/config/*.toml "$repo"/config/robots/*.toml "$repo"/config/scenarios/*.toml; do
    put_conf "$f" "$confdir/${f#"$repo"/config/}"
done
put_rendered "$here/config/controller_robot.toml.in" "$confdir/controller_robot.toml" conf
put_rendered "$here/config/miqp-walk.env.in" "$confdir/miqp-walk.env" conf
for u in miqp-walk-controller miqp-walk-bridge; do
    put_rendered "$here/systemd/$u.service.in" "$unitdir/$u.service" ours
done
put "$here/config/tmpfiles.conf" "$sysconfdir/tmpfiles.d/miqp-walk.conf" 0644
if [ "$login_user" = 1 ]; then
    echo "note: $user is not a system user (uid > $sys_uid_max): logind must keep its shared memory"
    put "$here/config/logind-removeipc.conf" "$sysconfdir/systemd/logind.conf.d/miqp-walk.conf" 0644
fi
put "$repo/docs/deploying.md" "$docdir/deploying.md" 0644

# --- systemd ------------------------------------------------------------------------------------
# Only for the system's own unit directory, with systemd running.
if [ -z "$destdir" ] && [ "$sysconfdir" = /etc ] && [ -d /run/systemd/system ]; then
    act systemctl daemon-reload
    [ "$login_user" = 0 ] || act systemctl restart systemd-logind
fi
cat <<EOF

Installed$([ "$dry" = 1 ] && echo " (dry run: nothing changed)")$([ -n "$destdir" ] && echo " under $destdir").
Next (docs/deploying.md):
  $bindir/controller check-rt --config $confdir/controller_robot.toml --robot $confdir/robots/icub.toml
  systemctl enable --now miqp-walk-controller miqp-walk-bridge
  journalctl -u miqp-walk-controller -u miqp-walk-bridge -f
EOF
