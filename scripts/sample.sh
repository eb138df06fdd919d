#!/usr/bin/env bash
# The main job on the bundled sample session (samples/session: a simulated two-floor building with
# two photographed evacuation plans, a 200 m foot-IMU walk over both floors and three RGB-D
# captures): 'indoormap demo', which runs 'indoormap run samples/session' and says what to open.
EXTRAS="" source "$(dirname "$0")/_venv.sh"
indoormap demo -o "${1:-out/demo}"
