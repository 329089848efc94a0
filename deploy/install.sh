#!/usr/bin/env bash
# Install, update, roll back or remove the pvswarm agent as a hardened systemd service.
# Debian 12 / Ubuntu 22.04+ / Raspberry Pi OS (64-bit), amd64 and arm64. Run as root.
# `install.sh --help` lists the options; README.md "Deploying on a drone" walks through them.
set -euo pipefail

readonly PREFIX=/opt/pvswarm               # the units' ExecStart points into $PREFIX/current
readonly CONF_DIR=/etc/pvswarm
readonly STATE_DIR=/var/lib/pvswarm
readonly UNIT_DIR=/usr/local/lib/systemd/system
readonly SYSUSERS_FILE=/usr/local/lib/sysusers.d/pvswarm.conf
readonly TMPFILES_FILE=/usr/local/lib/tmpfiles.d/pvswarm.conf
readonly SERVICE_USER=pvswarm
readonly UNIT=pvswarm-agent.service
readonly TEMPLATE_UNIT=pvswarm-agent@.service
readonly EX_USAGE=64

ROOT=""
DRY_RUN=0
ACTION=install
PURGE=0
WHEEL=""
SOURCE=""
WHEELHOUSE=""
PYTHON=/usr/bin/python3
CONFIG_SOURCE=""
DRONE_ID=""
FLEET_ID=fleet
SECRET_SOURCE=""
INSTANCES=()
ENABLE=1
START=1
KEEP=2
SCRIPT_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
WORK_DIR=""
CHANGED=0                                  # set when a file or the current release changed

usage() {
    cat <<'EOF'
Usage: install.sh [OPTIONS]

Install or update pvswarm in /opt/pvswarm (one virtualenv per release), create the
`pvswarm` system user (groups dialout, video), write /etc/pvswarm/agent.toml if it is
absent (never overwritten), create the fleet secret /etc/pvswarm/fleet.key (0600), install
and enable pvswarm-agent.service. Running it again changes nothing that is already right.

Source of the software (default: build a wheel from the source tree holding this script):
  --wheel PATH         install this pvswarm wheel
  --source DIR         build the wheel from this source tree
  --wheelhouse DIR     offline: take every dependency from DIR (pip --no-index)
  --python PATH        interpreter for the virtualenv, 3.11+ (default /usr/bin/python3)

Configuration (only used when a file does not exist yet, except --secret-file):
  --config FILE        initial agent.toml instead of the template
  --drone-id ID        drone_id for a new config (default: this host's name)
  --fleet-id ID        fleet_id for a new config (default: fleet)
  --secret-file FILE   install this fleet secret (replaces a different one); without it a
                       random secret is generated if none exists
  --instance NAME      write /etc/pvswarm/NAME.toml and enable pvswarm-agent@NAME instead of
                       pvswarm-agent (several agents on one host); repeatable

Service:
  --no-enable          install the unit but neither enable nor start it
  --no-start           enable the unit but do not start (or restart) it now
  --keep N             releases kept in /opt/pvswarm/releases (default 2: current, previous)

Other actions:
  --rollback           switch back to the previous release and restart the service
  --uninstall          remove the service and the software; keeps config, secret, data, user
  --purge              with --uninstall: also remove /etc/pvswarm, /var/lib/pvswarm, the user

  --root DIR           stage everything under DIR (image builders, tests): no service is
                       started; the user is added to DIR/etc/passwd if DIR has one, else
                       systemd-sysusers creates it at first boot
  --dry-run            print every action and change nothing
  -h, --help           this text
EOF
}

say() { printf 'pvswarm-install: %s\n' "$*" >&2; }
die() { say "error: $*"; exit 1; }
usage_error() { say "error: $*"; say "see --help"; exit "$EX_USAGE"; }

# Runs a command, or only prints it under --dry-run.
run() {
    if ((DRY_RUN)); then
        printf '+ %s\n' "$(printf '%q ' "$@")"
    else
        "$@"
    fi
}

parse_args() {
    while (($#)); do
        case $1 in
            --wheel) WHEEL=${2:?--wheel needs a path}; shift ;;
            --source) SOURCE=${2:?--source needs a directory}; shift ;;
            --wheelhouse) WHEELHOUSE=${2:?--wheelhouse needs a directory}; shift ;;
            --python) PYTHON=${2:?--python needs a path}; shift ;;
            --config) CONFIG_SOURCE=${2:?--config needs a file}; shift ;;
            --drone-id) DRONE_ID=${2:?--drone-id needs a value}; shift ;;
            --fleet-id) FLEET_ID=${2:?--fleet-id needs a value}; shift ;;
            --secret-file) SECRET_SOURCE=${2:?--secret-file needs a file}; shift ;;
            --instance) INSTANCES+=("${2:?--instance needs a name}"); shift ;;
            --no-enable) ENABLE=0; START=0 ;;
            --no-start) START=0 ;;
            --keep) KEEP=${2:?--keep needs a number}; shift ;;
            --rollback) ACTION=rollback ;;
            --uninstall) ACTION=uninstall ;;
            --purge) PURGE=1 ;;
            --root) ROOT=${2:?--root needs a directory}; shift ;;
            --dry-run) DRY_RUN=1 ;;
            -h | --help) usage; exit 0 ;;
            *) usage_error "unknown option: $1" ;;
        esac
        shift
    done
    [[ $KEEP =~ ^[1-9][0-9]*$ ]] || usage_error "--keep needs a positive number"
    ((PURGE == 0)) || [[ $ACTION == uninstall ]] || usage_error "--purge goes with --uninstall"
    local id
    for id in "$DRONE_ID" "$FLEET_ID" "${INSTANCES[@]}"; do
        [[ -z $id || $id =~ ^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$ ]] ||
            usage_error "'$id' is not a valid id (letters, digits, _ . -; at most 32)"
    done
    if [[ -n $ROOT ]]; then
        [[ -d $ROOT ]] || usage_error "--root $ROOT is not a directory"
        ROOT=$(cd "$ROOT" && pwd)
        [[ $ROOT != / ]] || ROOT=""
    fi
    if ((!DRY_RUN)) && [[ -z $ROOT ]] && ((EUID != 0)); then
        die "run as root (or use --dry-run, or --root DIR to stage)"
    fi
}

cleanup() { [[ -z $WORK_DIR ]] || rm -rf "$WORK_DIR"; }

# --- users and ownership ---------------------------------------------------------------

# Numeric id of a user or group in the target system, empty if it does not exist (yet).
lookup_id() {
    local db=$1 name=$2
    if [[ -n $ROOT ]]; then
        [[ -f $ROOT/etc/$db ]] || return 0
        awk -F: -v n="$name" '$1 == n { print $3; exit }' "$ROOT/etc/$db"
    else
        getent "$db" "$name" | cut -d: -f3 || true
    fi
}

ensure_user() {
    if [[ -n $ROOT && ! -f $ROOT/etc/passwd ]]; then
        say "user $SERVICE_USER: created at first boot by systemd-sysusers ($SYSUSERS_FILE)"
        return
    fi
    local sysusers_args=()
    [[ -z $ROOT ]] || sysusers_args=(--root="$ROOT")
    if command -v systemd-sysusers >/dev/null; then
        run systemd-sysusers "${sysusers_args[@]}" "$ROOT$SYSUSERS_FILE"
    elif [[ -z $(lookup_id passwd "$SERVICE_USER") ]]; then
        local prefix_args=()
        [[ -z $ROOT ]] || prefix_args=(--prefix "$ROOT")
        run useradd "${prefix_args[@]}" --system --user-group --home-dir "$STATE_DIR" \
            --no-create-home --shell /usr/sbin/nologin --groups dialout,video \
            --comment "pvswarm drone agent" "$SERVICE_USER"
    fi
}

# Installs a file with a mode and owner; the owner is left to tmpfiles.d at boot when the
# user does not exist in the target yet. Unchanged files are left alone.
put_file() {
    local src=$1 dest=$2 mode=$3 user=$4 group=$5
    local uid gid
    uid=$(lookup_id passwd "$user")
    gid=$(lookup_id group "$group")
    if ((DRY_RUN)); then
        printf '+ install %s -> %s (mode %s, %s:%s)\n' "$src" "$ROOT$dest" "$mode" "$user" "$group"
        return
    fi
    if ! cmp -s "$src" "$ROOT$dest"; then
        install -D -m "$mode" "$src" "$ROOT$dest"
        say "wrote $ROOT$dest"
        CHANGED=1
    fi
    chmod "$mode" "$ROOT$dest"
    if [[ -n $uid && -n $gid ]] && ((EUID == 0)); then
        chown "$uid:$gid" "$ROOT$dest"
    fi
}

# --- the software ------------------------------------------------------------------------

check_python() {
    [[ -x $PYTHON ]] || die "no interpreter at $PYTHON (apt-get install python3)"
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' ||
        die "$PYTHON is older than 3.11"
    "$PYTHON" -c 'import venv, ensurepip' 2>/dev/null ||
        die "$PYTHON cannot create virtualenvs (apt-get install python3-venv)"
    local real
    real=$(readlink -f "$PYTHON")
    case $real in
        /home/* | /root/* | /run/user/*)
            die "$real is under a home directory, which the service cannot see (ProtectHome)" ;;
    esac
}

pip_source_args() {
    if [[ -n $WHEELHOUSE ]]; then
        printf '%s\n' --no-index --find-links "$WHEELHOUSE"
    fi
}

# Prints the path of the wheel to install, building it from the source tree if needed.
resolve_wheel() {
    if [[ -n $WHEEL ]]; then
        [[ -f $WHEEL && $WHEEL == *.whl ]] || die "--wheel $WHEEL is not a wheel file"
        printf '%s\n' "$WHEEL"
        return
    fi
    local src=${SOURCE:-$SCRIPT_DIR/..}
    [[ -f $src/pyproject.toml ]] ||
        die "no source tree at $src: give --wheel PATH (or --source DIR)"
    src=$(cd "$src" && pwd)
    if ((DRY_RUN)); then
        say "would build a wheel from $src"
        printf '%s\n' "$src/dist/pvswarm-VERSION-py3-none-any.whl"
        return
    fi
    local dir=$WORK_DIR builder=$WORK_DIR/build-venv
    say "building a wheel from $src"
    "$PYTHON" -m venv "$builder"
    local -a sources
    mapfile -t sources < <(pip_source_args)
    "$builder/bin/python" -m pip wheel --quiet --disable-pip-version-check --no-deps \
        "${sources[@]}" --wheel-dir "$dir/wheel" "$src" >&2
    compgen -G "$dir/wheel/pvswarm-*.whl" | head -n 1
}

# Release directory name: version plus a digest of the wheel, so a rebuilt wheel of the
# same version is a new release and reinstalling the same wheel is a no-op.
release_name() {
    local wheel=$1 version digest
    version=$(basename "$wheel" | cut -d- -f2)
    if [[ -f $wheel ]]; then
        digest=$(sha256sum "$wheel" | cut -c1-12)
    else
        digest=unbuilt
    fi
    printf 'pvswarm-%s-%s\n' "$version" "$digest"
}

# Rewrites the staging root out of the scripts of a venv built under --root.
relocate_venv() {
    local venv=$1
    local file
    while IFS= read -r -d '' file; do
        if grep -qF "$ROOT$PREFIX" "$file"; then
            sed -i "s|$ROOT$PREFIX|$PREFIX|g" "$file"
        fi
    done < <(find "$venv/bin" "$venv/pyvenv.cfg" -maxdepth 1 -type f -print0)
}

install_release() {
    local wheel=$1 name=$2
    local release=$PREFIX/releases/$name
    if [[ -f $ROOT$release/.complete ]]; then
        say "release $name is already installed"
        return
    fi
    say "installing release $name"
    run rm -rf "$ROOT$release"
    run install -d -m 0755 "$ROOT$PREFIX/releases"
    run "$PYTHON" -m venv "$ROOT$release"
    local -a sources
    mapfile -t sources < <(pip_source_args)
    run "$ROOT$release/bin/python" -m pip install --quiet --disable-pip-version-check \
        --no-input "${sources[@]}" "$wheel"
    # A release that cannot even print its help never becomes current.
    run "$ROOT$release/bin/pvswarm" --help >/dev/null
    run install -m 0644 "$wheel" "$ROOT$release/"
    [[ -z $ROOT ]] || ((DRY_RUN)) || relocate_venv "$ROOT$release"
    run touch "$ROOT$release/.complete"
}

# Points a symlink at a target atomically (rename over the old link).
point_link() {
    local link=$1 target=$2
    if [[ $(readlink "$link" 2>/dev/null) == "$target" ]]; then
        return
    fi
    run ln -sfn "$target" "$link.new"
    run mv -T "$link.new" "$link"
}

activate_release() {
    local name=$1
    local current
    current=$(readlink "$ROOT$PREFIX/current" 2>/dev/null || true)
    if [[ $current == "releases/$name" ]]; then
        return
    fi
    if [[ -n $current ]]; then
        point_link "$ROOT$PREFIX/previous" "$current"
    fi
    point_link "$ROOT$PREFIX/current" "releases/$name"
    CHANGED=1
    say "current release: $name${current:+ (previous: ${current#releases/})}"
}

prune_releases() {
    local keep_current keep_previous dir
    keep_current=$(readlink "$ROOT$PREFIX/current" 2>/dev/null || true)
    keep_previous=$(readlink "$ROOT$PREFIX/previous" 2>/dev/null || true)
    local -a others=()
    for dir in "$ROOT$PREFIX"/releases/pvswarm-*; do
        [[ -d $dir ]] || continue
        local rel=releases/${dir##*/}
        [[ $rel == "$keep_current" || $rel == "$keep_previous" ]] || others+=("$dir")
    done
    # Newest first by modification time; keep KEEP releases in all, current and previous first.
    local kept=0
    [[ -z $keep_current ]] || kept=$((kept + 1))
    [[ -z $keep_previous ]] || kept=$((kept + 1))
    local -a sorted=()
    if ((${#others[@]})); then
        mapfile -t sorted < <(ls -1dt "${others[@]}")
    fi
    for dir in "${sorted[@]}"; do
        if ((kept < KEEP)); then
            kept=$((kept + 1))
        else
            say "removing old release ${dir##*/}"
            run rm -rf "$dir"
        fi
    done
}

# Deployment files shipped inside the current release (they match its version).
assets_dir() {
    local release=$1 dir
    if ((DRY_RUN)) && [[ ! -d $ROOT$release ]]; then
        printf '%s\n' "$SCRIPT_DIR"
        return
    fi
    dir=$(compgen -G "$ROOT$release/lib/python3*/site-packages/deploy" | head -n 1 || true)
    [[ -n $dir ]] || die "release $release has no deploy/ assets"
    printf '%s\n' "$dir"
}

install_system_files() {
    local assets=$1
    put_file "$assets/$UNIT" "$UNIT_DIR/$UNIT" 0644 root root
    put_file "$assets/$TEMPLATE_UNIT" "$UNIT_DIR/$TEMPLATE_UNIT" 0644 root root
    put_file "$assets/sysusers.conf" "$SYSUSERS_FILE" 0644 root root
    put_file "$assets/tmpfiles.conf" "$TMPFILES_FILE" 0644 root root
    put_file "$assets/install.sh" "$PREFIX/install.sh" 0755 root root
}

# --- configuration and secret ------------------------------------------------------------

default_drone_id() {
    local name
    name=$(hostname 2>/dev/null || printf 'drone')
    name=$(printf '%s' "$name" | tr -c 'A-Za-z0-9_.-' '-' | cut -c1-32)
    printf '%s\n' "${name:-drone}"
}

# Writes a config from the template (or --config) unless the file exists already.
write_config() {
    local assets=$1 dest=$2 drone_id=$3 data_dir=$4
    if [[ -e $ROOT$dest ]]; then
        say "keeping existing $ROOT$dest"
        return
    fi
    local template=${CONFIG_SOURCE:-$assets/templates/agent.toml}
    [[ -f $template ]] || die "no config template at $template"
    if ((DRY_RUN)); then
        printf '+ write %s from %s (drone_id %s, fleet_id %s, mode 0640, root:%s)\n' \
            "$ROOT$dest" "$template" "$drone_id" "$FLEET_ID" "$SERVICE_USER"
        return
    fi
    local rendered
    rendered=$WORK_DIR/$(basename "$dest")
    sed -e "s|@DRONE_ID@|$drone_id|g" -e "s|@FLEET_ID@|$FLEET_ID|g" \
        -e "s|@DATA_DIR@|$data_dir|g" -e "s|@CONF_DIR@|$CONF_DIR|g" "$template" >"$rendered"
    put_file "$rendered" "$dest" 0640 root "$SERVICE_USER"
}

install_secret() {
    local dest=$CONF_DIR/fleet.key
    if [[ -n $SECRET_SOURCE ]]; then
        [[ -r $SECRET_SOURCE ]] || die "cannot read --secret-file $SECRET_SOURCE"
        local size
        size=$(tr -d '[:space:]' <"$SECRET_SOURCE" | wc -c)
        ((size >= 16)) || die "--secret-file $SECRET_SOURCE holds $size bytes; a secret needs >= 16"
        if [[ -e $ROOT$dest ]] && ! cmp -s "$SECRET_SOURCE" "$ROOT$dest"; then
            say "replacing the fleet secret in $ROOT$dest"
        fi
        put_file "$SECRET_SOURCE" "$dest" 0600 "$SERVICE_USER" "$SERVICE_USER"
        return
    fi
    if [[ -e $ROOT$dest ]]; then
        put_file "$ROOT$dest" "$dest" 0600 "$SERVICE_USER" "$SERVICE_USER"
        return
    fi
    if ((DRY_RUN)); then
        printf '+ generate a random fleet secret in %s (mode 0600, %s)\n' "$ROOT$dest" "$SERVICE_USER"
        return
    fi
    local fresh=$WORK_DIR/fleet.key
    (umask 077 && od -An -tx1 -N32 /dev/urandom | tr -d ' \n' >"$fresh" && echo >>"$fresh")
    put_file "$fresh" "$dest" 0600 "$SERVICE_USER" "$SERVICE_USER"
    say "generated a new fleet secret: every drone of the fleet needs this same file;"
    say "copy $dest to the others and install it there with --secret-file"
}

# --- systemd -------------------------------------------------------------------------------

units_to_enable() {
    if ((${#INSTANCES[@]})); then
        local name
        for name in "${INSTANCES[@]}"; do printf 'pvswarm-agent@%s.service\n' "$name"; done
    else
        printf '%s\n' "$UNIT"
    fi
}

enable_units() {
    local -a units
    mapfile -t units < <(units_to_enable)
    if [[ -n $ROOT ]]; then
        ((ENABLE)) || return 0
        if command -v systemctl >/dev/null; then
            run systemctl --root="$ROOT" --quiet enable "${units[@]}"
        else
            local unit wants=$ROOT/etc/systemd/system/multi-user.target.wants
            run install -d -m 0755 "$wants"
            for unit in "${units[@]}"; do
                local file=${unit/@*./@.}
                run ln -sfn "$UNIT_DIR/$file" "$wants/$unit"
            done
        fi
        return
    fi
    run systemctl daemon-reload
    ((ENABLE)) || return 0
    run systemctl --quiet enable "${units[@]}"
    ((START)) || return 0
    local unit
    for unit in "${units[@]}"; do
        if systemctl --quiet is-active "$unit"; then
            if ((CHANGED)); then
                say "restarting $unit to pick up the changes"
                run systemctl restart "$unit"
            else
                say "$unit is running and nothing changed"
            fi
        else
            run systemctl start "$unit"
        fi
    done
}

do_install() {
    check_python
    local wheel name release assets
    wheel=$(resolve_wheel)
    name=$(release_name "$wheel")
    release=$PREFIX/releases/$name
    install_release "$wheel" "$name"
    assets=$(assets_dir "$release")
    install_system_files "$assets"
    ensure_user
    run install -d -m 0755 "$ROOT$CONF_DIR"
    if ((${#INSTANCES[@]})); then
        local instance
        for instance in "${INSTANCES[@]}"; do
            write_config "$assets" "$CONF_DIR/$instance.toml" "$instance" "$STATE_DIR/$instance"
        done
    else
        write_config "$assets" "$CONF_DIR/agent.toml" "${DRONE_ID:-$(default_drone_id)}" "$STATE_DIR"
    fi
    install_secret
    if [[ -z $ROOT ]] && command -v systemd-tmpfiles >/dev/null; then
        run systemd-tmpfiles --create "$TMPFILES_FILE"
    fi
    activate_release "$name"
    prune_releases
    enable_units
    say "done${ROOT:+ (staged in $ROOT)}"
}

do_rollback() {
    local current previous
    current=$(readlink "$ROOT$PREFIX/current" 2>/dev/null || true)
    previous=$(readlink "$ROOT$PREFIX/previous" 2>/dev/null || true)
    [[ -n $previous && -d $ROOT$PREFIX/$previous ]] || die "no previous release to roll back to"
    say "rolling back from ${current#releases/} to ${previous#releases/}"
    point_link "$ROOT$PREFIX/current" "$previous"
    [[ -z $current ]] || point_link "$ROOT$PREFIX/previous" "$current"
    install_system_files "$(assets_dir "$PREFIX/$previous")"
    if [[ -z $ROOT ]]; then
        run systemctl daemon-reload
        local -a units
        mapfile -t units < <(systemctl list-units --plain --no-legend --state=active \
            'pvswarm-agent.service' 'pvswarm-agent@*.service' | awk '{print $1}')
        ((${#units[@]} == 0)) || run systemctl restart "${units[@]}"
    fi
}

do_uninstall() {
    if [[ -z $ROOT ]]; then
        local -a units
        mapfile -t units < <(systemctl list-units --all --plain --no-legend \
            'pvswarm-agent.service' 'pvswarm-agent@*.service' | awk '{print $1}')
        run systemctl disable --now "$UNIT" "${units[@]}" 2>/dev/null || true
    elif command -v systemctl >/dev/null && [[ -e $ROOT$UNIT_DIR/$UNIT ]]; then
        run systemctl --root="$ROOT" --quiet disable "$UNIT" 2>/dev/null || true
    fi
    local link
    for link in "$ROOT"/etc/systemd/system/*.wants/pvswarm-agent*.service; do
        [[ ! -L $link ]] || run rm -f "$link"
    done
    run rm -f "$ROOT$UNIT_DIR/$UNIT" "$ROOT$UNIT_DIR/$TEMPLATE_UNIT" "$ROOT$SYSUSERS_FILE" \
        "$ROOT$TMPFILES_FILE"
    run rm -rf "$ROOT$PREFIX"
    [[ -n $ROOT ]] || run systemctl daemon-reload
    if ((PURGE)); then
        run rm -rf "$ROOT$CONF_DIR" "$ROOT$STATE_DIR" "$ROOT/var/lib/private/pvswarm"
        if [[ -n $(lookup_id passwd "$SERVICE_USER") ]]; then
            local -a prefix_args=()
            [[ -z $ROOT ]] || prefix_args=(--prefix "$ROOT")
            run userdel "${prefix_args[@]}" "$SERVICE_USER"
        fi
        if [[ -n $(lookup_id group "$SERVICE_USER") ]]; then
            local -a prefix_args=()
            [[ -z $ROOT ]] || prefix_args=(--prefix "$ROOT")
            run groupdel "${prefix_args[@]}" "$SERVICE_USER"
        fi
        say "removed pvswarm with its configuration, secret, data and user"
    else
        say "removed pvswarm; kept $CONF_DIR, $STATE_DIR and the $SERVICE_USER user (--purge removes them)"
    fi
}

main() {
    parse_args "$@"
    trap cleanup EXIT
    ((DRY_RUN)) || WORK_DIR=$(mktemp -d "${TMPDIR:-/tmp}/pvswarm-install.XXXXXX")
    ((DRY_RUN == 0)) || say "dry run: nothing is changed"
    case $ACTION in
        install) do_install ;;
        rollback) do_rollback ;;
        uninstall) do_uninstall ;;
    esac
}

main "$@"
