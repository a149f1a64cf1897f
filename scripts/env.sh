# Source me: activates .venv and the colcon workspace in install/ (what `ros2 run` would see).
_r2_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_r2_repo/.venv/bin/activate"
# colcon's setup scripts read unset variables: relax nounset while sourcing them.
_r2_nounset=0; case $- in *u*) _r2_nounset=1; set +u;; esac
# shellcheck disable=SC1091
source "$_r2_repo/install/setup.bash"
[ "$_r2_nounset" = 1 ] && set -u
unset _r2_repo _r2_nounset
