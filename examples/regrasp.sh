#!/bin/sh
# Two pick-inspect-place trees for a cube that slips out of the gripper during the lift,
# built with btuf's edit commands (usage: sh examples/regrasp.sh [FOLDER], default trees/):
#
#   pick_inspect_place.toml          the thesis's phase-2 sequence: no grasp condition, so
#                                    a cube that slips out makes the lift fail;
#   pick_inspect_place_regrasp.toml  backward chained (postcondition-precondition-action):
#                                    Inspected? <- [Grasped? <- [free, reach, grasp],
#                                    Lifted? <- lift, inspect], then place. Its action lists
#                                    are reactive, so ObjectGraspedWithGripper? is re-checked
#                                    every tick while the lift and the inspection run: when the
#                                    cube slips out, the grasp branch runs again (re-grasp).
#                                    Every action before the last of a list is guarded by its
#                                    postcondition, so re-checking never starts it again while
#                                    it holds (btuf check: no reactive-restart).
set -e
BTUF=${BTUF:-btuf}
DIR=${1:-trees}
mkdir -p "$DIR"
plain=$DIR/pick_inspect_place.toml
regrasp=$DIR/pick_inspect_place_regrasp.toml
rm -f "$plain" "$DIR/.pick_inspect_place.toml.history" "$regrasp" "$DIR/.pick_inspect_place_regrasp.toml.history"

$BTUF new "$plain" --name pick-inspect-place >/dev/null
$BTUF add-condition "$plain" ObjectPlacedOnTable >/dev/null
for skill in FreeArmFromUnderneathTable ReachObjectWithArm GraspObjectWithGripper \
             LiftObjectFromTableWithArm InspectObjectWhileLiftedFromTable PlaceObjectOnTable; do
  $BTUF add-action "$plain" $skill >/dev/null
done

$BTUF new "$regrasp" --from "$plain" --name pick-inspect-place-regrasp >/dev/null
# Inspected? <- [lift, inspect] in place of the lift (a4); the old inspect (a5) goes.
$BTUF chain "$regrasp" --replace a4 --condition ObjectInspectedWhileLiftedFromTable \
  --action LiftObjectFromTableWithArm --action InspectObjectWhileLiftedFromTable >/dev/null
$BTUF remove "$regrasp" a5 >/dev/null
# Grasped? <- [free, reach, grasp] first in that branch's actions (bs1).
$BTUF remove "$regrasp" a2 >/dev/null
$BTUF move "$regrasp" a3 --in bs1 --at 0 >/dev/null
$BTUF chain "$regrasp" --replace a3 --condition ObjectGraspedWithGripper \
  --action ReachObjectWithArm --action GraspObjectWithGripper >/dev/null
$BTUF move "$regrasp" a1 --in bs2 --at 0 >/dev/null
# Lifted? <- lift: while the inspection runs, a lift that holds is not started again.
$BTUF chain "$regrasp" --replace a7 --condition ObjectLiftedFromTable \
  --action LiftObjectFromTableWithArm >/dev/null
# Backward chaining re-checks the preconditions while later actions run: reactive lists.
$BTUF set "$regrasp" S1 --reactive >/dev/null
$BTUF set "$regrasp" bs1 --reactive >/dev/null
