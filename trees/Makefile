# The thesis's experiment (chapter 4, handout), built step by step with btuf commands the
# way a user types them, and run headless in the PyBullet world.
#
#   make            every tree, its picture, its run and the run's picture
#   make -j4        the same in parallel (each tree has its own files)
#   make metrics    the thesis's objective metrics of each tree, counted on its task's scene
#   make clean      remove everything built here
#
# Each tree T gets: T.toml (built by the recipe), T.png (the tree), T.run.json (the run's
# report), T.trace.jsonl (every status change) and T.trace.png (the tree coloured by the run).
# Runs that the handout expects to fail are checked to fail (exit 1), and their fixes to succeed.

BTUF ?= btuf
SEED ?= 0
RUN = $(BTUF) run --seed $(SEED) --json
# The handout's motion pipeline, in order; each recipe adds these one `add-action` at a time.
PICK = FreeArmFromUnderneathTable ReachObjectWithArm GraspObjectWithGripper \
       LiftObjectFromTableWithArm InspectObjectWhileLiftedFromTable PlaceObjectOnTable
add-actions = for skill in $(1); do $(BTUF) add-action $@ $$skill || exit 1; done

TREES = pick_inspect_place pick_inspect_place_obstacle \
        subtask1 subtask1_fixed subtask2 subtask2_fixed subtask3 subtask3_fixed

.PHONY: all clean metrics $(TREES)
.DELETE_ON_ERROR:

all: $(TREES)

$(TREES): %: %.png %.trace.png

%.png: %.toml
	$(BTUF) render $< -o $@

%.trace.png: %.toml %.trace.jsonl
	$(BTUF) render $< --trace $*.trace.jsonl -o $@

# --- Task 1, phase 2: pick the object, inspect it, place it back (7 edits) -------------
pick_inspect_place.toml:
	rm -f $@ .$@.history
	$(BTUF) new $@ --name pick-inspect-place
	$(BTUF) add-condition $@ ObjectPlacedOnTable
	$(call add-actions,$(PICK))

# It succeeds on the table without an obstacle...
pick_inspect_place.trace.jsonl: pick_inspect_place.toml
	$(RUN) $< --scene pick_place --trace $@ --snapshot snapshots/pick_inspect_place > pick_inspect_place.run.json

# ...and fails safely when the unforeseen obstacle is there: the robot asks for help.
pick_inspect_place.obstacle.trace.jsonl: pick_inspect_place.toml
	$(RUN) $< --scene pick_place_obstacle --trace $@ --snapshot snapshots/pick_inspect_place.obstacle \
	  > pick_inspect_place.obstacle.run.json; test $$? -eq 1

# --- Task 1, phase 3: adapt a copy with one chained branch (2 edits) ------------------
# ObstacleRemoved? ← RemoveObstacleWithGripper, after freeing the arm and before reaching,
# so the obstacle is removed only when it is there.
pick_inspect_place_obstacle.toml: pick_inspect_place.toml pick_inspect_place.obstacle.trace.jsonl
	rm -f $@ .$@.history
	$(BTUF) new $@ --from $< --name pick-inspect-place-obstacle
	$(BTUF) chain $@ --at 1 --condition ObstacleRemoved --action RemoveObstacleWithGripper

pick_inspect_place_obstacle.trace.jsonl: pick_inspect_place_obstacle.toml
	$(RUN) $< --scene pick_place --trace pick_inspect_place_obstacle.clear.trace.jsonl \
	  > pick_inspect_place_obstacle.clear.run.json
	$(RUN) $< --scene pick_place_obstacle --trace $@ --snapshot snapshots/pick_inspect_place_obstacle \
	  > pick_inspect_place_obstacle.run.json

# --- Task 2: three prepared trees that fail, each fixed with one edit ------------------
# Subtask 1: the grasp is missing, so the lift finds nothing in the gripper.
subtask1.toml:
	rm -f $@ .$@.history
	$(BTUF) new $@ --name subtask1
	$(BTUF) add-condition $@ ObjectPlacedOnTable
	$(call add-actions,$(filter-out GraspObjectWithGripper,$(PICK)))

subtask1_fixed.toml: subtask1.toml
	rm -f $@ .$@.history
	$(BTUF) new $@ --from $<
	$(BTUF) add-action $@ GraspObjectWithGripper --at 2

# Subtask 2: a superfluous chained branch grasps before reaching, so the tree fails
# before it ever removes the obstacle.
subtask2.toml:
	rm -f $@ .$@.history
	$(BTUF) new $@ --name subtask2
	$(BTUF) add-condition $@ ObjectPlacedOnTable
	$(BTUF) add-action $@ FreeArmFromUnderneathTable
	$(BTUF) chain $@ --condition ObjectGraspedWithGripper --action GraspObjectWithGripper
	$(BTUF) chain $@ --condition ObstacleRemoved --action RemoveObstacleWithGripper
	$(call add-actions,$(filter-out FreeArmFromUnderneathTable,$(PICK)))

subtask2_fixed.toml: subtask2.toml
	rm -f $@ .$@.history
	$(BTUF) new $@ --from $<
	$(BTUF) remove $@ bc1

# Subtask 3: no goal condition, so every consecutive run repeats the whole motion pipeline.
subtask3.toml:
	rm -f $@ .$@.history
	$(BTUF) new $@ --name subtask3
	$(call add-actions,$(PICK))

subtask3_fixed.toml: subtask3.toml
	rm -f $@ .$@.history
	$(BTUF) new $@ --from $<
	$(BTUF) add-condition $@ ObjectPlacedOnTable

# Runs of the subtasks: the broken ones must fail (exit 1), the fixed ones succeed.
subtask1.trace.jsonl subtask2.trace.jsonl: %.trace.jsonl: %.toml
	$(RUN) $< --scene $(SCENE_$*) --trace $@ > $*.run.json; test $$? -eq 1
subtask1_fixed.trace.jsonl subtask2_fixed.trace.jsonl: %_fixed.trace.jsonl: %_fixed.toml
	$(RUN) $< --scene $(SCENE_$*) --trace $@ > $*_fixed.run.json
SCENE_subtask1 = pick_place
SCENE_subtask2 = pick_place_obstacle
# Subtask 3 is about consecutive runs: two in the same world.
subtask3.trace.jsonl subtask3_fixed.trace.jsonl: %.trace.jsonl: %.toml
	$(RUN) $< --scene pick_place --repeat 2 --trace $@ > $*.run.json

# --- The thesis's objective metrics (Tables 4.3 and 4.4) -------------------------------
# AC and TBTN from each tree's history; RC counts only the runs on the scene of the task the
# tree solves (the Makefile also runs the phase-2 tree on the obstacle scene, to show its
# failure, and the phase-3 tree on the clear one: those runs belong to no task's count).
TASK_SCENE_pick_inspect_place = pick_place
TASK_SCENE_pick_inspect_place_obstacle = pick_place_obstacle
TASK_SCENE_subtask1_fixed = pick_place
TASK_SCENE_subtask2_fixed = pick_place_obstacle
TASK_SCENE_subtask3_fixed = pick_place
SOLUTIONS = pick_inspect_place pick_inspect_place_obstacle subtask1_fixed subtask2_fixed subtask3_fixed

%.metrics.json: %.toml %.trace.png
	$(BTUF) stats $< --scene $(TASK_SCENE_$*) --json > $@

metrics: $(SOLUTIONS:=.metrics.json)
	@$(foreach t,$(SOLUTIONS),printf '%-28s on %-20s ' $(t) $(TASK_SCENE_$(t)); \
	  $(BTUF) stats $(t).toml --scene $(TASK_SCENE_$(t)) | head -n 4 | paste -s -d ' ' -;)

clean:
	rm -f *.toml .*.toml.history .*.toml.lock *.png *.jsonl *.json
	rm -rf snapshots
