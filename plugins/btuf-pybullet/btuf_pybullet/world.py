"""The simulator btuf's engine drives: build a scene, step physics, take pictures.

The engine calls ``reset(scene, seed)`` once, then ``root.tick_once(); step()``
in a loop. Skills only set targets; ``step`` advances ``steps_per_tick`` physics
steps and, after every physics step, records robot contacts and checks the
active skill's proximity guard, so a motion stops before it hits something.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import os
import random
from types import SimpleNamespace

from btuf_cli.api import BtufError, SimulatorError

from . import board, geom, png, saved
from .handling import Handling
from .quiet_pybullet import p
from .robot import Panda
from .scene import DISTURBANCES, VARIABLES, bounds, load_scene


GUARD_SLACK = 0.02  # m added to every prefilter box (see Guard)
SLIP_FORCE = 0.1    # N per finger while the grip slackens (object.slip): far below the cube's weight


def _grown(box, by):
    lo, hi = box
    return [v - by for v in lo], [v + by for v in hi]


def _overlap(a, b) -> bool:
    return all(a[0][i] <= b[1][i] and b[0][i] <= a[1][i] for i in range(3))


class Guard:
    """Stop the arm when one of its links comes within ``distance`` of a body.

    Checked after every physics step and exact there: a link trips it when
    ``getClosestPoints`` (on the current poses) finds it within the distance.
    Measuring the whole arm against every guarded body each step was most of the
    plugin's time, so a broadphase query prefilters it: ``getOverlappingObjects``
    on each body's box grown by its distance plus GUARD_SLACK names the arm links
    whose boxes come that close, and only those links are measured. A link within
    ``distance`` of a body has its box within ``distance`` of the body's box, so
    the prefilter drops no link that could trip. The slack covers that Bullet's
    broadphase boxes date from the start of the last physics step: 2 cm per step
    is 4.8 m/s, far above the arm's speeds (and Bullet grows those boxes by its
    own contact threshold on top). Static bodies whose grown boxes overlap (the
    floor and the pedestal) share one query; moving bodies (obstacle, object) are
    boxed anew every step. Static clusters are first asked once per tick with
    boxes grown by a tick's worth of slack more: a cluster no arm link comes
    near then cannot be reached during that tick, and is not asked per step.
    All of it assumes what the slack says: no point of the arm moves more than
    GUARD_SLACK in one physics step (measured: at most 6 mm, the free-arm swing).
    """

    def __init__(self, entries, static=frozenset(), client=0, steps_per_tick=8):
        # entries: (body id, distance in metres, set of robot links or None for all, name)
        self.entries = [e for e in entries if e[0] is not None]
        clusters, self.moving = [], []
        for i, (body, distance, links, _name) in enumerate(self.entries):
            grow = distance + GUARD_SLACK
            if body in static:
                clusters.append((_grown(p.getAABB(body, physicsClientId=client), grow), [i]))
            else:
                self.moving.append((i, body, grow, links))
        merged = True
        while merged:  # union the boxes of static bodies that overlap, so they cost one query
            merged = False
            for a in range(len(clusters)):
                for b in range(a + 1, len(clusters)):
                    (box_a, ia), (box_b, ib) = clusters[a], clusters[b]
                    if _overlap(box_a, box_b):
                        lo = [min(x, y) for x, y in zip(box_a[0], box_b[0])]
                        hi = [max(x, y) for x, y in zip(box_a[1], box_b[1])]
                        clusters[a] = ((lo, hi), ia + ib)
                        del clusters[b]
                        merged = True
                        break
                if merged:
                    break
        self.static = []
        reach = steps_per_tick * GUARD_SLACK  # how much closer a link can come during one tick
        for (lo, hi), ids in clusters:
            sets = [self.entries[i][2] for i in ids]
            allowed = None if any(s is None for s in sets) else frozenset().union(*sets)
            far = ([v - reach for v in lo], [v + reach for v in hi])
            self.static.append((lo, hi, tuple(ids), allowed, far))  # allowed: the links any entry guards

    def static_near(self, robot, client):
        """The static clusters an arm link can come close to during the next tick (see World.step)."""
        near = []
        for cluster in self.static:
            allowed, (lo, hi) = cluster[3], cluster[4]
            hits = p.getOverlappingObjects(lo, hi, physicsClientId=client)
            if hits and any(b == robot and (allowed is None or k in allowed) for b, k in hits):
                near.append(cluster)
        return near


def _fits(scene):
    if scene.obstacle is None and any(d.what.startswith("obstacle.") for d in scene.disturb):
        raise BtufError(f"{os.path.basename(scene.path)}: the scene has no obstacle to disturb")
    return scene


class World:
    """A PyBullet world with the thesis's Panda, table, object and optional obstacle.

    Public (``btuf_pybullet.api``, API 1), read-only for skills and conditions:

    - ``time`` simulated seconds since the reset; ``tick_period`` seconds per tick;
      ``steps`` physics steps since the reset;
    - ``robot`` the :class:`~btuf_pybullet.robot.Panda`; ``client`` the PyBullet client
      id, for queries of your own (never step or reset bodies: the engine steps);
    - the bodies (PyBullet ids): ``object`` (the cube), ``obstacle`` (None when the scene
      drew none), ``table``, ``plane``, ``pedestal``;
    - sizes: ``object_size`` (the cube's edge, m), ``obstacle_size`` ([depth towards the
      robot, width, height], or None), ``table_top`` and ``table_bottom`` (z of the table
      top's faces), ``table_footprint`` (x0, x1, y0, y1);
    - ``object_start`` where the cube stood after the reset; ``scene`` the scene file as
      read, one attribute per section and key of the scene schema (``scene.robot.home``);
    - :meth:`object_pose`, :meth:`body_speed`, :meth:`body_spin`, :meth:`normal_force`, :meth:`closest`,
      :meth:`contact_force`, :meth:`state`.

    ``pictures`` (True unless btuf's engine says a run takes none) decides whether the next
    ``reset`` loads the visual meshes that ``frame`` and ``snapshot`` draw; a skill that
    renders camera images through ``client`` itself sees neither the Panda nor the table
    without them.

    Everything else (the guard, ``active_skill``, ``contacts``, ``set_guard``) is internal:
    :class:`~btuf_pybullet.skill_base.MotionSkill` drives it.
    """

    #: what ``btuf run/sweep --vary`` may set: {path: (low, high, help)} (btuf_cli.api)
    variables = {path: (*bounds(path), why) for path, (_s, _k, why) in VARIABLES.items()}
    #: the forms of ``--disturb`` (btuf_cli.api)
    disturbances = DISTURBANCES

    @staticmethod
    def check_overrides(scene_path: str, overrides: dict) -> None:
        """Raise BtufError when ``overrides`` do not fit the scene (before any world starts)."""
        _fits(load_scene(scene_path, overrides))

    def __init__(self, gui: bool = False, **options):
        if options:
            raise BtufError(f"pybullet simulator: unknown option(s) {', '.join(sorted(options))} "
                            "(it takes none: the scene file sets up the world)")
        self.gui = gui
        self.pictures = True
        self.drawable = False  # whether the world now loaded has its visual meshes
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise SimulatorError("cannot connect to PyBullet (GUI needs a display)")
        self.ik_client = p.connect(p.DIRECT)
        self.steps_per_tick = 8
        self.tick_period = 8 / 240
        self.time = 0.0
        self.steps = 0
        self.scene = None
        self.robot = None
        self.guard = None
        self.guard_trip = None
        self.active_skill = None
        self.static_bodies = frozenset()
        self.contacts: dict[tuple[int, int], float] = {}
        self.handling = Handling()
        self.removed: set[str] = set()
        self.pending: list = []
        self.slipping: list = []

    # -- building ---------------------------------------------------------
    def reset(self, scene_path: str, seed: int, overrides: dict | None = None) -> None:
        """Build the world from a scene file; the seed draws every random offset;
        ``overrides`` change scene fields and add disturbances (``scene.apply_overrides``)."""
        scene = _fits(load_scene(scene_path, overrides))  # a bad file leaves the current world as it was
        self._require_connected()
        self.robot = None  # until the new world is complete, step() refuses
        try:
            self._build(scene, random.Random(seed))
        except BaseException:
            self.scene = self.robot = None
            raise
        self.start = {name: self.object_pose(body)[0] for name, body in self._movables().items()}
        self.removed: set[str] = set()

    def _build(self, scene, rng):
        self.scene = scene
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.resetSimulation(physicsClientId=self.ik_client)
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=c)
        rate = scene.physics.rate_hz
        self.steps_per_tick = scene.physics.steps_per_tick
        self.tick_period = self.steps_per_tick / rate
        p.setTimeStep(1.0 / rate, physicsClientId=c)
        p.setGravity(0, 0, -scene.physics.gravity, physicsClientId=c)

        self.drawable = visuals = self.pictures or self.gui
        unseen = 0 if visuals else p.URDF_IGNORE_VISUAL_SHAPES
        self.plane = p.loadURDF(scene.plane.urdf_path, physicsClientId=c)
        self.pedestal = self._box(scene.pedestal.size, scene.pedestal.position, 0.0, 0.0, 0.8, scene.pedestal.color)
        self.table = p.loadURDF(scene.table.urdf_path, scene.table.position, useFixedBase=True, flags=unseen,
                                physicsClientId=c)
        p.changeDynamics(self.table, -1, lateralFriction=scene.table.friction, physicsClientId=c)
        lo, hi = p.getAABB(self.table, physicsClientId=c)
        self.table_top = hi[2]
        self.table_bottom = lo[2]
        self.table_footprint = (lo[0], hi[0], lo[1], hi[1])

        self.robot = Panda(c, self.ik_client, scene.robot.urdf_path, scene.robot.base, scene.robot.grip_force,
                           visuals=visuals)
        start = scene.robot.tucked if scene.robot.start == "tucked" else scene.robot.home
        self.robot.place_joints(start, 0.0 if scene.robot.start == "tucked" else 0.04)

        self.object_size = scene.object.size
        self.object = self._load_object(scene, rng)
        self.pending = list(scene.disturb)  # disturbances still to come
        self.slipping: list = []  # object.slip: [until when, the grip force to give back]
        self.disturbed: list[dict] = []  # those that happened: what, when
        self.started: dict[str, float] = {}  # when each action first took the arm
        self.hidden_obstacle = None
        self.obstacle = self._load_obstacle(scene, rng)
        self.obstacle_size = list(scene.obstacle.size) if self.obstacle is not None else None
        self.static_bodies = frozenset((self.plane, self.pedestal, self.table))  # never move
        self.names = {self.plane: "floor", self.pedestal: "pedestal", self.table: "table", self.object: "object"}
        if self.obstacle is not None:
            self.names[self.obstacle] = "obstacle"
        self.object_start = self.object_pose()[0]

        self.time = 0.0
        self.steps = 0
        self.guard = None
        self.guard_trip = None
        self.active_skill = None
        self.contacts = {}
        self.handling = Handling()  # the cube's history, for the facts that need one
        board.clear()
        board.publish(board.ARM_FREE, scene.robot.start == "home")
        if self.gui:
            cam = scene.camera
            p.resetDebugVisualizerCamera(cam.distance, cam.yaw, cam.pitch, cam.target, physicsClientId=c)
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=c)

    def _box(self, size, position, yaw, mass, friction, color):
        c = self.client
        half = [s / 2 for s in size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=color, physicsClientId=c)
        body = p.createMultiBody(mass, col, vis, position, p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=c)
        return body

    def _load_object(self, scene, rng):
        c, o = self.client, scene.object
        body = p.loadURDF(o.urdf_path, [0, 0, -5], physicsClientId=c)
        lo, hi = p.getAABB(body, physicsClientId=c)
        edge = hi[0] - lo[0]
        if abs(edge - o.size) > 0.005:
            name = os.path.basename(scene.path)
            raise BtufError(f"{name}: object.size = {o.size} but {o.urdf} is {edge:.3f} m wide")
        x = o.xy[0] + rng.uniform(*o.randomize.x)
        y = o.xy[1] + rng.uniform(*o.randomize.y)
        yaw = o.yaw + rng.uniform(*o.randomize.yaw)
        pos = [x, y, self.table_top + o.size / 2 + 0.0005]
        p.resetBasePositionAndOrientation(body, pos, p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c)
        p.changeDynamics(body, -1, mass=o.mass, lateralFriction=o.friction, physicsClientId=c)
        p.changeVisualShape(body, -1, rgbaColor=o.color, physicsClientId=c)
        return body

    def _load_obstacle(self, scene, rng):
        ob = scene.obstacle
        if ob is None:
            return None
        draws = [rng.random(), rng.uniform(*ob.gap), rng.uniform(*ob.lateral), rng.uniform(*ob.yaw)]
        if draws[0] >= ob.probability:
            return None
        obj = self.object_pose()[0]
        x = obj[0] - self.object_size / 2 - draws[1] - ob.size[0] / 2
        pos = [x, obj[1] + draws[2], self.table_top + ob.size[2] / 2 + 0.0005]
        if any(d.what == "obstacle.appear" for d in self.pending):  # built when it appears
            self.hidden_obstacle = (ob.size, pos, draws[3], ob.mass, ob.friction, ob.color)
            return None
        return self._box(ob.size, pos, draws[3], ob.mass, ob.friction, ob.color)

    # -- disturbances (scene ``disturb``, ``btuf run --disturb``) -----------
    def _disturb(self) -> None:
        """Before a tick's physics: let the disturbances that are due happen, physically."""
        skill = self.active_skill
        if skill is not None:
            self.started.setdefault(type(skill).__name__, self.time)
        if self.slipping and self.time >= self.slipping[0] - 1e-9:  # the grip comes back
            self.robot.grip_force = self.slipping[1]
            self.robot.grip(self.robot.finger_target)
            self.slipping = []
        due = [d for d in self.pending if (self.time >= d.at - 1e-9 if d.action is None else
                                           d.action in self.started
                                           and self.time >= self.started[d.action] + d.delay - 1e-9)]
        for d in due:
            self.pending.remove(d)
            body = self.object if d.what.startswith("object.") else self.obstacle
            if d.what == "obstacle.appear":
                if self.hidden_obstacle is None:
                    continue  # the seed drew no obstacle
                self._appear()
                self.start["obstacle"] = self.object_pose(self.obstacle)[0]
            elif body is None:
                continue
            elif d.what.endswith(".impulse"):  # one physics step of force J/dt at the centre of mass
                dt = self.tick_period / self.steps_per_tick
                pos, _ = self.object_pose(body)
                p.applyExternalForce(body, -1, [v / dt for v in d.values], pos, p.WORLD_FRAME,
                                     physicsClientId=self.client)
            elif d.what == "object.slip":  # the fingers' force drops below what holds the cube's weight
                until = self.time + d.values[0]
                if self.slipping:
                    self.slipping[0] = max(self.slipping[0], until)
                else:
                    self.slipping = [until, self.robot.grip_force]
                self.robot.grip_force = SLIP_FORCE
                self.robot.grip(self.robot.finger_target)
            else:  # moved by the operator
                _, orn = self.object_pose(body)
                p.resetBasePositionAndOrientation(body, d.values, orn, physicsClientId=self.client)
                p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
            self.disturbed.append({"what": d.text, "time": round(self.time, 6)})

    def _appear(self) -> None:
        """Build the obstacle the scene keeps hidden until ``obstacle.appear``."""
        self.obstacle = self._box(*self.hidden_obstacle)
        self.hidden_obstacle = None
        self.obstacle_size = list(self.scene.obstacle.size)
        self.names[self.obstacle] = "obstacle"

    # -- running ----------------------------------------------------------
    def step(self) -> None:
        """Advance one tick: ``steps_per_tick`` physics steps with contact and guard checks."""
        self._require_connected()
        if self.robot is None:
            raise SimulatorError("step before reset: no scene loaded")
        c, robot, guard = self.client, self.robot.body, self.guard
        step, contact_points = p.stepSimulation, p.getContactPoints
        contacts = {}
        near = ()
        if guard is not None and self.guard_trip is None:  # right after reset: ask all, per step
            near = guard.static_near(robot, c) if self.steps else guard.static
        watch = guard is not None and bool(near or guard.moving)
        if self.pending or self.slipping:
            self._disturb()
        for _ in range(self.steps_per_tick):
            step(physicsClientId=c)
            self.steps += 1
            for pt in contact_points(bodyA=robot, physicsClientId=c):
                k = (pt[2], pt[3])
                if pt[9] > contacts.get(k, -1.0):
                    contacts[k] = pt[9]
            if watch and self.guard_trip is None:
                self._check_guard(near)
        self.contacts = contacts
        self.time += self.tick_period
        self.handling.update(self)

    def _check_guard(self, clusters=None):
        """After a physics step: trip the guard if an arm link is within its distance of a body.

        ``clusters``: the static clusters to ask (``Guard.static_near``; all of them when None).
        """
        c, robot, guard = self.client, self.robot.body, self.guard
        overlapping = p.getOverlappingObjects
        near = None  # entry index -> arm links whose boxes come close enough to be measured
        for lo, hi, ids, allowed, _far in guard.static if clusters is None else clusters:
            hits = overlapping(lo, hi, physicsClientId=c)
            if hits:
                links = [k for b, k in hits if b == robot and (allowed is None or k in allowed)]
                if links:
                    near = near or {}
                    for i in ids:
                        near[i] = links
        for i, body, grow, allowed in guard.moving:
            lo, hi = p.getAABB(body, physicsClientId=c)
            hits = overlapping([lo[0] - grow, lo[1] - grow, lo[2] - grow],
                               [hi[0] + grow, hi[1] + grow, hi[2] + grow], physicsClientId=c)
            if hits:
                links = [k for b, k in hits if b == robot and (allowed is None or k in allowed)]
                if links:
                    near = near or {}
                    near[i] = links
        if near is None:
            return
        for i in sorted(near):  # entries in the skill's order, links in index order
            body, distance, allowed, _name = guard.entries[i]
            for link in sorted({k for k in near[i] if allowed is None or k in allowed}):
                pts = p.getClosestPoints(robot, body, distance, linkIndexA=link, physicsClientId=c)
                if pts:
                    self._trip(body, pts[0])
                    return

    def _trip(self, body, pt):
        self.guard_trip = SimpleNamespace(body=body, name=self.names.get(body, str(body)), link=pt[3],
                                          distance=pt[8])
        self.robot.hold()

    def check_guard_exactly(self):
        """The guard without its prefilter: the first (body, closest point) that trips it, or None.

        What ``step`` computes, the slow way (every arm link against every guarded body);
        tests compare the two. Changes nothing.
        """
        if self.guard is None:
            return None
        for body, distance, links, _name in self.guard.entries:
            for pt in p.getClosestPoints(self.robot.body, body, distance, physicsClientId=self.client):
                if links is None or pt[3] in links:
                    return body, pt
        return None

    def set_guard(self, entries) -> None:
        """Arm a proximity guard for the running skill (None to disarm)."""
        self.guard = Guard(entries, self.static_bodies, self.client, self.steps_per_tick) if entries else None
        self.guard_trip = None

    def contact_force(self, body: int, links=None):
        """Largest robot contact force on ``body`` during the last tick; None when no contact."""
        forces = [f for (b, link), f in self.contacts.items() if b == body and (links is None or link in links)]
        return max(forces) if forces else None

    # -- reading ----------------------------------------------------------
    def object_pose(self, body=None):
        """([x, y, z], [qx, qy, qz, qw]) of the cube, or of ``body``."""
        pos, orn = p.getBasePositionAndOrientation(self.object if body is None else body, physicsClientId=self.client)
        return list(pos), list(orn)

    def body_speed(self, body) -> float:
        """Linear speed of ``body`` in m/s."""
        lin, _ = p.getBaseVelocity(body, physicsClientId=self.client)
        return geom.norm(lin)

    def body_spin(self, body) -> float:
        """Angular speed of ``body`` in rad/s (a cube toppling over an edge barely moves its centre)."""
        _, ang = p.getBaseVelocity(body, physicsClientId=self.client)
        return geom.norm(ang)

    def normal_force(self, body_a, body_b, link_a=-2) -> float:
        """Summed normal force between two bodies at the current state."""
        kwargs = {} if link_a == -2 else {"linkIndexA": link_a}
        pts = p.getContactPoints(bodyA=body_a, bodyB=body_b, physicsClientId=self.client, **kwargs)
        return sum(pt[9] for pt in pts)

    def closest(self, body_a, body_b, max_distance=0.2, link_a=None) -> float:
        """Smallest distance between two bodies (max_distance when farther)."""
        kwargs = {} if link_a is None else {"linkIndexA": link_a}
        pts = p.getClosestPoints(body_a, body_b, max_distance, physicsClientId=self.client, **kwargs)
        return min((pt[8] for pt in pts), default=max_distance)

    def _movables(self) -> dict:
        bodies = {"object": self.object}
        if self.obstacle is not None:
            bodies["obstacle"] = self.obstacle
        return bodies

    def state(self) -> dict:
        """Where the free bodies are and how far they moved since the reset (for run reports)."""
        result = {}
        for name, body in self._movables().items():
            now = self.object_pose(body)[0]
            result[name] = {
                "position": [round(v, 4) for v in now],
                "moved": round(geom.norm([a - b for a, b in zip(now, self.start[name])]), 4),
                "on_table": abs(now[2] - self.start[name][2]) < 0.01,
            }
        if self.disturbed:
            result["disturbances"] = list(self.disturbed)
        return result

    # -- world files (btuf run --world, btuf world) -----------------------
    #: what ``change`` offers (``btuf world set``)
    changes = ("object.position=X,Y,Z", "obstacle.position=X,Y,Z", "obstacle.remove")

    def save(self) -> dict:
        """The whole world as JSON-able data: PyBullet's own saved state (``saveBullet``:
        every body's pose, joint positions, velocities and the contact cache that warm-starts
        the solver), the clock, the last tick's contacts, the motor targets (which Bullet's
        file does not hold), the scene's start poses, and where its disturbances stand: those
        still to come (by their place in the scene's ``disturb`` list), when each action first
        took the arm, and a slip in progress. A disturbance that happened never happens again
        in the same world."""
        import base64
        import tempfile

        if self.robot is None:
            raise SimulatorError("save before reset: no scene loaded")
        self._require_connected()
        with tempfile.TemporaryDirectory(prefix="btuf-world-") as folder:
            path = os.path.join(folder, "world.bullet")
            p.saveBullet(path, physicsClientId=self.client)
            with open(path, "rb") as handle:
                blob = handle.read()
        return {
            "bullet": base64.b64encode(blob).decode("ascii"),
            "time": self.time,
            "steps": self.steps,
            "contacts": [[body, link, force] for (body, link), force in sorted(self.contacts.items())],
            "arm_target": list(self.robot.target),
            "finger_target": self.robot.finger_target,
            "start": self.start,
            "removed": sorted(self.removed),
            "bodies": self.bodies(),
            "handling": self.handling.save(),
            "disturb": {
                "pending": [i for i, d in enumerate(self.scene.disturb) if any(d is q for q in self.pending)],
                "started": dict(sorted(self.started.items())),
                "slipping": list(self.slipping),
            },
        }

    @staticmethod
    def check_state(state: dict) -> None:
        """Refuse a saved state that ``save`` could not have written (btuf_pybullet.saved)."""
        saved.check(state)

    def restore(self, scene_path: str, seed: int, state: dict) -> None:
        """Rebuild the world from its scene and seed, then put back what ``save`` returned."""
        import tempfile

        values = saved.check(state)
        disturb = values["disturb"]
        self.reset(scene_path, seed)
        if disturb is not None:
            if not set(disturb["pending"]) <= set(range(len(self.scene.disturb))):
                raise BtufError("the saved PyBullet state's disturb.pending does not fit the scene's disturb list")
            self.pending = [self.scene.disturb[i] for i in disturb["pending"]]
            self.started = disturb["started"]
            if self.hidden_obstacle is not None and not any(d.what == "obstacle.appear" for d in self.pending):
                self._appear()  # it appeared before the world was saved
            if disturb["slipping"]:
                self.slipping = disturb["slipping"]
                self.robot.grip_force = SLIP_FORCE
        for name in values["removed"]:
            self._remove(name)
        if not set(self._movables()) <= set(values["start"]):  # a removed body keeps its start
            raise BtufError(f"the saved PyBullet state's start must hold the start positions of "
                            f"{' and '.join(sorted(self._movables()))}")
        blob = values["blob"]
        with tempfile.TemporaryDirectory(prefix="btuf-world-") as folder:
            path = os.path.join(folder, "world.bullet")
            with open(path, "wb") as handle:
                handle.write(blob)
            try:
                p.restoreState(fileName=path, physicsClientId=self.client)
            except p.error as exc:
                raise BtufError(f"PyBullet cannot restore the saved state ({exc}): it holds other bodies "
                                "than the scene builds, or is damaged") from None
        self.robot.command(values["arm"])
        self.robot.grip(values["fingers"])
        self.time, self.steps, self.contacts = values["time"], values["steps"], values["contacts"]
        self.start = values["start"]
        if values["handling"] is None:  # an older world file: what can be seen now (held or not; nothing inspected)
            self.handling = Handling()
            self.handling.update(self)
        else:
            self.handling = Handling.load(values["handling"])

    def change(self, setting: str, value: str | None) -> None:
        """Change the world between runs, as the operator in the thesis's experiment did."""
        offered = "; offered: " + ", ".join(self.changes)
        name, _, what = setting.partition(".")
        body = {"object": self.object, "obstacle": self.obstacle}.get(name)
        if name not in ("object", "obstacle") or what not in ("position", "remove") or (
                name, what) == ("object", "remove"):
            raise BtufError(f"cannot change {setting!r}{offered}")
        if body is None:
            raise BtufError(f"there is no {name} in this world (any more)")
        if what == "remove":
            if value is not None:
                raise BtufError(f"{setting} takes no value")
            self._remove(name)
            return
        try:
            xyz = [float(v) for v in (value or "").split(",")]
        except ValueError:
            xyz = []
        if len(xyz) != 3 or not all(abs(v) < 5.0 for v in xyz):
            raise BtufError(f"{setting} needs X,Y,Z in metres (each within 5 m), like {setting}=0.46,0,0.65")
        _, orn = self.object_pose(body)
        p.resetBasePositionAndOrientation(body, xyz, orn, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def _remove(self, name: str) -> None:
        body = self._movables().get(name)
        if body is None:
            return
        p.removeBody(body, physicsClientId=self.client)
        self.names.pop(body, None)
        if name == "obstacle":
            self.obstacle = None
        self.removed.add(name)

    def bodies(self) -> dict:
        """Poses for ``btuf world show``: the free bodies (and how far they moved since the
        scene's start) and the arm's joints."""
        out = {}
        for name, body in self._movables().items():
            pos, orn = self.object_pose(body)
            out[name] = {
                "position": [round(v, 6) for v in pos],
                "orientation": [round(v, 6) for v in orn],
                "moved": round(geom.norm([a - b for a, b in zip(pos, self.start[name])]), 6),
            }
        for name in sorted(self.removed):
            out[name] = {"removed": True}
        ee, _ = self.robot.ee()
        out["arm"] = {
            "joints": [round(v, 6) for v in self.robot.q()],
            "fingers": [round(v, 6) for v in self.robot.fingers()],
            "gripper": [round(v, 6) for v in ee],
        }
        return out

    # -- demonstrations and learned skills (btuf run --record-demo, btuf teach) --
    def demo_sample(self) -> dict:
        """One sample of a demonstration, now: time, the hand's pose, gripper, joints, facts."""
        from .learned import sample

        return sample(self)

    def demo_conditions(self) -> list[str]:
        """The conditions every demonstration sample says hold or not (its ``facts``)."""
        from .learned import PREDICATES

        return sorted(PREDICATES)

    def demo_bodies(self) -> dict:
        """The free bodies' poses, now (where a demonstration starts)."""
        from .learned import bodies

        return bodies(self)

    def replay_start(self, sample: dict) -> None:
        """Start replaying a demonstration (``btuf demo facts``): the arm at its first sample."""
        from .learned import replay_start

        replay_start(self, sample)

    def replay(self, sample: dict, gripper: str) -> None:
        """Before the ticks up to a sample: its joint targets (inverse kinematics of its hand
        pose where it has no joints) and the gripper ``"open"`` or ``"close"``."""
        from .learned import replay

        replay(self, sample, gripper)

    def teleop_start(self) -> None:
        """Start a teleoperation session (``btuf demo record``): the arm at its home pose,
        the hand's target where the hand is."""
        from .teleop import Teleop

        self._teleop = Teleop(self)

    def teleop(self, jog: dict, gripper: str | None = None) -> None:
        """Before a tick: move the hand's target by ``jog`` (m/s along x, y, z; rad/s of yaw,
        tilt about the world's y axis and roll about its x axis)
        and open or close the gripper; inverse kinematics sets the joint targets."""
        self._teleop.move(jog, gripper)

    def teleop_keys(self) -> tuple[set, list]:
        """The window's keyboard as btuf's key names: (held now, pressed since the last call)."""
        return self._teleop.keys()

    def teleop_text(self, lines: list[str], status: str) -> list[int]:
        """Show the keys and the session's status in the window (nothing headless)."""
        return self._teleop.text(lines, status) if self.gui else []

    def learned_skill(self, doc: dict, **params):
        """The behaviour that executes a learned-skill file's primitive in this world."""
        from .learned import LearnedSkill

        return LearnedSkill(self, doc, **params)

    # -- pictures and shutdown --------------------------------------------
    def snapshot(self, path: str) -> None:
        """Write a PNG of the scene from the scene's camera (TinyRenderer, works headless)."""
        cam = self.scene.camera if self.scene is not None else None
        w, h, rgb = self.frame("wide", cam.width if cam else 640, cam.height if cam else 480)
        with open(path, "wb") as handle:
            handle.write(png.encode_rgb(w, h, rgb))

    #: The cameras ``frame`` offers: the scene's own wide view, and one close to the grasp.
    cameras = ("wide", "close")

    def camera_matrices(self, camera: str, width: int, height: int):
        """PyBullet's view and projection matrices of one of ``cameras``."""
        if camera not in self.cameras:
            raise BtufError(f"no camera {camera!r}; pybullet has {', '.join(self.cameras)}")
        cam = self.scene.camera
        if camera == "wide":
            target, distance, yaw, pitch = cam.target, cam.distance, cam.yaw, cam.pitch
        else:
            position, _ = p.getBasePositionAndOrientation(self.object, physicsClientId=self.client)
            target, distance, yaw, pitch = position, 0.55, cam.yaw + 20.0, -30.0
        view = p.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0, 2)
        return view, p.computeProjectionMatrixFOV(50, width / height, 0.05, 20.0)

    def frame(self, camera: str = "wide", width: int = 320, height: int = 240) -> tuple[int, int, bytes]:
        """One picture of the world now, as (width, height, RGB bytes): ``wide`` is the
        scene's camera; ``close`` looks at the cube from 0.55 m, near enough to see the
        fingers close. TinyRenderer, so it works without a screen or a GPU."""
        if self.scene is None:
            raise SimulatorError("a picture before reset: no scene loaded")
        if not self.drawable:
            raise SimulatorError("a picture of a world loaded without its visual meshes (pictures = False)")
        self._require_connected()
        view, proj = self.camera_matrices(camera, width, height)
        w, h, rgba, _, _ = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER,
                                            physicsClientId=self.client)
        if hasattr(rgba, "tobytes"):
            raw = rgba.astype("uint8").tobytes()
        else:
            raw = bytes(int(v) & 0xFF for v in rgba)
        return w, h, png.rgba_to_rgb(raw)

    def close(self) -> None:
        for client in (self.client, self.ik_client):
            try:
                if p.isConnected(physicsClientId=client):
                    p.disconnect(physicsClientId=client)
            except p.error:
                pass

    def _require_connected(self):
        if not p.isConnected(physicsClientId=self.client):
            raise SimulatorError("the PyBullet simulation is no longer connected (GUI window closed?)")

