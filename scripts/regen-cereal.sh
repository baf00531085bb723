#!/usr/bin/env bash
# Regenerates crates/alc_cereal/src/*_capnp.rs from the cereal schema in ../shared/data/cereal
# with capnpc and Debian's capnproto compiler (apt-get install capnproto).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ALC_UPDATE_CEREAL=1 cargo test -q -p alc_cereal --test drift
