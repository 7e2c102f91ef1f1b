#!/bin/sh
# Install Debian packages for the tests, waiting (bounded) for another package manager to finish first.
#
# Usage: deploy/apt/install.sh [--with-recommends] PACKAGE...   (root; APT_LOCK_TIMEOUT_S, default 300)
#
# `apt-get install` waits for dpkg's lock itself with DPkg::Lock::Timeout. apt 2.6 (bookworm) applies that
# option to dpkg's locks only: `apt-get update` fails at once while another `apt-get update` holds
# /var/lib/apt/lists/lock (measured), so that step is retried here, and only while the failure is a lock.
set -eu
timeout_s=${APT_LOCK_TIMEOUT_S:-300}
recommends=--no-install-recommends
if [ "${1:-}" = --with-recommends ]; then recommends=""; shift; fi
[ "$#" -gt 0 ] || { echo "usage: $0 PACKAGE..." >&2; exit 2; }
log=$(mktemp)
trap 'rm -f "$log"' EXIT
start=$(date +%s)
said=""
while ! apt-get update -qq -o DPkg::Lock::Timeout="$timeout_s" >"$log" 2>&1; do
  if ! grep -q "Could not get lock" "$log"; then cat "$log" >&2; exit 1; fi
  waited=$(( $(date +%s) - start ))
  if [ "$waited" -ge "$timeout_s" ]; then
    cat "$log" >&2
    echo "apt/install.sh: gave up after ${waited} s waiting for the package lists lock" >&2
    exit 1
  fi
  if [ -z "$said" ]; then
    echo "another package manager holds the lock; waiting up to ${timeout_s} s"
    said=1
  fi
  sleep 2
done
# stderr stays visible: apt's own "Waiting for cache lock" lines are the progress of that wait.
# shellcheck disable=SC2086
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $recommends \
  -o DPkg::Lock::Timeout="$timeout_s" "$@" >/dev/null
