"""Finding plugins (entry-point group ``btuf``) and building the registry through pluggy.

Order, as in pytest: built-in plugins first, then entry points (unless
``--no-plugins`` / ``BTUF_NO_PLUGINS=1``). One plugin is switched off by name, as pytest's
``-p no:NAME``: ``--disable-plugin NAME`` or ``BTUF_DISABLE_PLUGINS=a,b`` (its module is
never imported; ``btuf plugins`` lists it as disabled). Each plugin's hooks are called on their
own, so a plugin that fails to import or raises is recorded and shown by
``btuf plugins`` while everything else keeps working.

Names: a leaf that records its plugin (every leaf an edit adds) means that plugin's
entry. A bare name means the one registration there is, or one per simulator (every
simulator's ``Idler``, left to the run's simulator); where plugins clash on a name for a
simulator, the plugin that provides the simulator wins (``Registry.choices``).

Edit commands only need names, descriptions and parameters: they read a cached
copy of the registry (``registry_cached``) that is rebuilt when an installed
distribution changes, so an edit never pays for importing plugins or scanning
entry points.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from btuf_cli import __version__
from btuf_cli.errors import BtufError
from btuf_cli.text import say

#: Set once plugins' code has run in this process (load_registry): the process then
#: exits normally, with the interpreter's teardown (see __main__.py).
plugin_code_ran = False

GROUP = "btuf"
BUILTIN_PLUGINS = (("builtin", "btuf_cli.plugins.builtin"), ("learned", "btuf_cli.plugins.learned"))
HOOKS = {
    "skills": "btuf_register_skills",
    "conditions": "btuf_register_conditions",
    "simulators": "btuf_register_simulators",
    "scenes": "btuf_register_scenes",
}
CACHE_FORMAT = 4  # 2: start facts of simulators and scenes, parameter choices and bounds; 3: skips_when_achieved;
# 4: plugins switched off, and how a parameter shows in a demonstration
DISABLE_VARIABLE = "BTUF_DISABLE_PLUGINS"


def plugins_disabled() -> bool:
    return os.environ.get("BTUF_NO_PLUGINS", "") not in ("", "0")


def disabled_names() -> tuple[str, ...]:
    """The plugins switched off one by one (BTUF_DISABLE_PLUGINS, which ``--disable-plugin``
    extends for its command, so worker processes inherit it): sorted, without repeats."""
    return tuple(sorted({n.strip() for n in os.environ.get(DISABLE_VARIABLE, "").split(",") if n.strip()}))


@dataclass
class PluginInfo:
    name: str
    module: str
    distribution: str | None = None
    version: str | None = None
    builtin: bool = False
    error: str | None = None
    provides: dict = field(default_factory=dict)  # kind → [names]
    file: str | None = None
    disabled: bool = False  # switched off by --disable-plugin / BTUF_DISABLE_PLUGINS: not loaded


@dataclass
class Entry:
    """One registered skill, condition, simulator or scene, as plain data (cacheable)."""

    kind: str
    name: str
    plugin: str
    description: str = ""
    factory: str | None = None  # "module:attr", or None when only a callable was given
    params: list = field(default_factory=list)  # [{"name", "type", "default", "help"}]
    simulators: list = field(default_factory=list)
    requires: list = field(default_factory=list)
    achieves: list = field(default_factory=list)
    violates: list = field(default_factory=list)
    skips_when_achieved: bool | None = None  # skills: does nothing when its achieves hold already
    path: str | None = None  # scenes
    simulator: str | None = None  # scenes
    facts: list = field(default_factory=list)  # simulators and scenes: what holds when a run starts
    closed_world: bool | None = None  # simulators: every other declared fact does not hold at the start
    record: object = None  # the live record (not cached)

    def as_json(self) -> dict:
        data = {k: v for k, v in self.__dict__.items() if k != "record"}
        return {k: v for k, v in data.items() if v not in (None, [])}

    def works_with(self, simulator: str) -> bool:
        return not self.simulators or simulator in self.simulators


@dataclass
class Registry:
    plugins: list[PluginInfo] = field(default_factory=list)
    entries: dict = field(default_factory=lambda: {k: {} for k in HOOKS})  # kind → name → [Entry]
    live: bool = False  # built from loaded plugins (factories usable), not the cache

    # --- queries --------------------------------------------------------

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def broken(self) -> list[PluginInfo]:
        return [p for p in self.plugins if p.error]

    def active(self) -> list[PluginInfo]:
        """The plugins whose registrations count: loaded, neither broken nor switched off."""
        return [p for p in self.plugins if not p.error and not p.disabled]

    def incomplete_simulators(self) -> list[str]:
        """Simulators without an ``Idler`` skill (the guided structure needs one)."""
        idlers = self.entries["skills"].get("Idler", [])
        return [name for name in self.names("simulators") if not any(e.works_with(name) for e in idlers)]

    def missing(self, plugin: str | None, leaf: str, name: str | None = None) -> str | None:
        """Why the plugin a leaf records cannot serve it (not installed, switched off or broken),
        naming the leaf (``"a1 Knock"``) and how to get it (``pip install 'DIST>=X.Y'``, where
        btuf knows the distribution); for a learned skill ``name`` whose file is not found, that
        it must be unpacked or taught. None if it can."""
        if plugin is None:
            return None
        found = [p for p in self.plugins if p.name == plugin]
        if found and found[0].disabled:
            return (f"plugin {plugin!r} is switched off (--disable-plugin or {DISABLE_VARIABLE}); "
                    f"the tree's leaf {leaf} needs it")
        if found and found[0].error:
            return f"plugin {plugin!r} is broken (the tree's leaf {leaf} needs it): {found[0].error}"
        if found and plugin == "learned" and name is not None and not any(
                e.plugin == plugin for e in self.entries["skills"].get(name, [])):
            from btuf_cli.learning.skillfile import folders

            return (f"learned skill {name} missing (the tree's leaf {leaf} needs it): unpack the bundle or teach "
                    f"it (`btuf teach {name} DEMO…`); btuf looks for skills/{name}.toml in "
                    f"{', '.join(str(f) for f in folders())}")
        if found:
            return None
        from btuf_cli.sharing.requirements import hint, pip_command

        message = f"plugin {plugin!r} is not installed (the tree's leaf {leaf} needs it)"
        distribution, spec = hint(plugin)
        command = pip_command(distribution, spec)
        if command:
            message += f"; it comes with the distribution {distribution}: {command}"
        return message

    def find(self, kind: str, name: str, plugin: str | None = None, simulator: str | None = None) -> Entry:
        """The one entry a tree's name means; BtufError (exit 2) with close names otherwise."""
        return self.choices(kind, name, plugin, simulator)[0]

    def choices(self, kind: str, name: str, plugin: str | None = None, simulator: str | None = None) -> list[Entry]:
        """What ``name`` (of ``plugin``, for ``simulator``) may mean: one entry, or several
        for pairwise different simulators (every simulator's ``Idler``), so that the run's
        simulator picks. Where registrations clash, a simulator's own plugin wins (see
        :meth:`own`); a clash among the rest is an error naming the qualified choices."""
        what = _WHAT[kind]
        found = self.entries[kind].get(name, [])
        if not found:
            raise BtufError(self._unknown(kind, what, name))
        if plugin is not None:
            chosen = [e for e in found if e.plugin == plugin]
            if not chosen:
                owners = ", ".join(sorted(e.plugin for e in found))
                raise BtufError(f"plugin {plugin!r} provides no {what} {name!r} (it comes from {owners})")
            found = chosen
        if simulator is not None:
            usable = [e for e in found if e.works_with(simulator)]
            if not usable:
                sims = ", ".join(sorted({s for e in found for s in e.simulators}))
                raise BtufError(f"{what} {name!r} does not work with simulator {simulator!r} (only {sims})")
            found = usable
        if len(found) > 1 and _overlap(found):
            own = [e for e in found if self.own(e, simulator)]
            if not own or _overlap(own):
                owners = " and ".join(sorted(e.plugin for e in found))
                choices = " or ".join(f"{e.plugin}:{name}" for e in sorted(found, key=lambda e: e.plugin))
                raise BtufError(f"{what} {name!r} is registered by both {owners}; write {choices}")
            found = own
        return found

    def own(self, entry: Entry, simulator: str | None = None) -> bool:
        """Whether ``entry`` comes from the plugin that provides its simulator (``simulator``,
        or any it works with): btuf's built-in plugin for ``null``, btuf-pybullet for
        ``pybullet``. A bare name prefers these over add-ons that register the same name."""
        sims = [simulator] if simulator else (entry.simulators or self.names("simulators"))
        return any(e.plugin == entry.plugin for s in sims for e in self.entries["simulators"].get(s, []))

    def pin(self, kind: str, text: str) -> tuple[Entry, str | None]:
        """The entry an edit's ``Name`` or ``plugin:Name`` means, and the plugin to record in
        the leaf: the one chosen, so that a plugin installed later with the same name changes
        nothing; none where the name stands for several simulators' registrations."""
        from btuf_cli.document.model import split_name

        plugin, name = split_name(text, "condition" if kind == "conditions" else "action")
        found = self.choices(kind, name, plugin)
        return found[0], plugin or (found[0].plugin if len(found) == 1 else None)

    def typed(self, kind: str, entry: Entry) -> str:
        """The name to type in an edit for ``entry``: bare where a bare name means it, else
        ``plugin:Name``."""
        try:
            bare = entry in self.choices(kind, entry.name)
        except BtufError:
            bare = False
        return entry.name if bare else f"{entry.plugin}:{entry.name}"

    def conflicts(self) -> list[dict]:
        """Names that several plugins register for a common simulator (skills, conditions),
        or twice at all (simulators), with the plugin a bare name means (None: none)."""
        found = []
        for kind in ("skills", "conditions", "simulators"):
            for name, entries in sorted(self.entries[kind].items()):
                if len({e.plugin for e in entries}) < 2 or not _overlap(entries):
                    continue
                try:
                    means = self.choices(kind, name)
                except BtufError:
                    means = []
                found.append({"kind": kind, "name": name, "plugins": sorted({e.plugin for e in entries}),
                              "bare": means[0].plugin if len(means) == 1 else None})
        return found

    def _unknown(self, kind: str, what: str, name: str) -> str:
        other = {"skills": "conditions", "conditions": "skills"}.get(kind)
        if other and name in self.entries[other]:
            command = "add-condition" if other == "conditions" else "add-action"
            return f"{name!r} is a {other[:-1]}, not a {what} (use `btuf {command}`)"
        from btuf_cli.document.names import closest

        close = closest(name, self.names(kind))
        hint = f"; did you mean {', '.join(close)}?" if close else f" (see `btuf {'skills' if kind in ('skills', 'conditions') else 'plugins'}`)"
        return f"unknown {what} {name!r}{hint}"

    def check_params(self, entry: Entry, params: dict) -> dict:
        """Typed parameters with defaults left to the plugin; unknown keys and wrong types are errors."""
        from btuf_cli.document.params import coerce, within

        declared = {p["name"]: p for p in entry.params}
        owner = f"{entry.name}"
        checked = {}
        for key, value in params.items():
            if key not in declared:
                names = ", ".join(declared) or "none"
                raise BtufError(f"{owner} has no parameter {key!r} (its parameters: {names})")
            checked[key] = within(coerce(value, declared[key]["type"], key, owner), declared[key], owner)
        return checked


_WHAT = {"skills": "skill", "conditions": "condition", "simulators": "simulator", "scenes": "scene"}


def software(plugins) -> dict:
    """Distribution (or plugin name) → version of every plugin in use (neither broken nor
    switched off), sorted: what a sweep's results file and a bundle's manifest record."""
    used = [p for p in plugins if not p.error and not getattr(p, "disabled", False)]
    return dict(sorted({info.distribution or info.name: info.version for info in used}.items()))


def _overlap(entries: list[Entry]) -> bool:
    """Two registrations clash unless they declare disjoint simulators."""
    for i, a in enumerate(entries):
        for b in entries[i + 1 :]:
            if not a.simulators or not b.simulators or set(a.simulators) & set(b.simulators):
                return True
    return False


# --- building the registry from plugins -----------------------------------


def _entry_from_record(kind: str, plugin: str, record) -> Entry:
    from btuf_cli.api import Condition, Scene, Simulator, Skill

    expected = {"skills": Skill, "conditions": Condition, "simulators": Simulator, "scenes": Scene}[kind]
    if not isinstance(record, expected):
        raise TypeError(f"register() for {kind} takes a btuf_cli.api.{expected.__name__}, got {type(record).__name__}")
    entry = Entry(kind=kind, name=record.name, plugin=plugin, description=record.description, record=record)
    if kind == "scenes":
        entry.path = str(record.path)
        entry.simulator = record.simulator
        entry.facts = list(record.facts)
        return entry
    entry.factory = record.factory if isinstance(record.factory, str) else None
    if kind == "simulators":
        entry.facts = list(record.facts)
        entry.closed_world = record.closed_world or None
    if kind in ("skills", "conditions"):
        entry.params = [_param_json(p) for p in record.params]
        entry.simulators = list(record.simulators)
        entry.requires = list(record.requires)
        entry.achieves = list(record.achieves)
        entry.violates = list(record.violates)
    if kind == "skills":
        entry.skips_when_achieved = bool(record.skips_when_achieved) or None
    return entry


def _param_json(param) -> dict:
    """A declared parameter as plain data; choices and bounds only when declared."""
    data = {"name": param.name, "type": param.type_name, "default": param.default, "help": param.help}
    if param.choices:
        data["choices"] = list(param.choices)
    for bound in ("min", "max"):
        if getattr(param, bound) is not None:
            data[bound] = getattr(param, bound)
    if isinstance(param.shown, str):
        data["shown"] = param.shown
    return data


def load_registry(no_plugins: bool | None = None, extra: tuple = ()) -> Registry:
    """Import plugins and call their hooks (the expensive, live path: used by run, plugins, skills).

    ``extra`` adds in-process plugins as ``(name, object)`` pairs (tests, embedding).
    """
    import pluggy

    from btuf_cli.plugins import hookspecs

    global plugin_code_ran
    plugin_code_ran = True
    if no_plugins is None:
        no_plugins = plugins_disabled()
    manager = pluggy.PluginManager(GROUP)
    manager.add_hookspecs(hookspecs)
    tracing = bool(os.environ.get("BTUF_TRACE_HOOKS"))
    if tracing:
        manager.trace.root.setwriter(sys.stderr.write)
        manager.enable_tracing()
    registry = Registry(live=True)
    loaded: list[tuple[PluginInfo, object]] = []
    off = set(disabled_names())
    for name, module_name in BUILTIN_PLUGINS:
        import importlib

        info = PluginInfo(name, module_name, "btuf-cli", __version__, builtin=True, disabled=name in off)
        if info.disabled:
            registry.plugins.append(info)
            continue
        loaded.append((info, importlib.import_module(module_name)))
    for name, obj in extra:
        loaded.append((PluginInfo(name, getattr(obj, "__name__", repr(obj))), obj))
    if not no_plugins:
        from importlib.metadata import entry_points

        for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name):
            info = PluginInfo(ep.name, ep.value, disabled=ep.name in off)
            if ep.dist is not None:
                info.distribution, info.version = ep.dist.name, ep.dist.version
            if info.disabled:  # as pytest's -p no:NAME: never imported
                registry.plugins.append(info)
                continue
            try:
                obj = ep.load()
                info.file = getattr(sys.modules.get(ep.module), "__file__", None)
                loaded.append((info, obj))
            except Exception as exc:  # a broken plugin must never take btuf down
                info.error = f"import failed: {type(exc).__name__}: {exc}"
                registry.plugins.append(info)
    for info, obj in loaded:
        try:
            manager.register(obj, name=info.name)
        except Exception as exc:
            info.error = f"cannot register: {type(exc).__name__}: {exc}"
            registry.plugins.append(info)
            continue
        info.file = info.file or getattr(obj, "__file__", None)
        unknown = [h.name for h in manager.get_hookcallers(obj) or [] if not h.has_spec()]
        if unknown:
            info.error = f"unknown hook {', '.join(sorted(unknown))} (see btuf_cli/hookspecs.py)"
        registry.plugins.append(info)
    registry.plugins.sort(key=lambda p: (not p.builtin, p.name))
    all_plugins = manager.get_plugins()
    for info in registry.plugins:
        if info.error or info.disabled:
            continue
        plugin = manager.get_plugin(info.name)
        others = [p for p in all_plugins if p is not plugin]
        if tracing:
            sys.stderr.write(f"btuf: calling the hooks of plugin {info.name!r}\n")
        for kind, hook_name in HOOKS.items():
            found: list[Entry] = []

            def register(record, kind=kind, found=found, info=info):
                found.append(_entry_from_record(kind, info.name, record))
                if tracing:  # pluggy's trace shows only the hooks' return value (None)
                    sys.stderr.write(f"      registered {_traced(found[-1])}\n")

            try:
                manager.subset_hook_caller(hook_name, remove_plugins=others)(register=register)
            except Exception as exc:
                info.error = f"hook {hook_name} raised {type(exc).__name__}: {exc}"
                break
            for entry in found:
                registry.entries[kind].setdefault(entry.name, []).append(entry)
                info.provides.setdefault(kind, []).append(entry.name)
    return registry


def _traced(entry: Entry) -> str:
    """One registration as BTUF_TRACE_HOOKS shows it."""
    detail = entry.path if entry.kind == "scenes" else (entry.factory or "a callable")
    where = f"; for {', '.join(entry.simulators)}" if entry.simulators else ""
    return f"{_WHAT[entry.kind]} {entry.name} ({detail}{where})"


def warn_broken(registry: Registry) -> None:
    for info in registry.broken():
        say(f"btuf: warning: plugin {info.name!r} is broken and was skipped: {info.error}")


# --- the cache used by edit commands --------------------------------------


def _cache_for(no_plugins: bool) -> str:
    """What a registry cache entry was made for: this environment, Python and btuf, the
    plugins switched off, and the folders learned skills are read from (./skills/ depends
    on the current folder, skills/ beside the tree on the tree)."""
    from btuf_cli.learning.skillfile import folders

    return (f"{sys.prefix}|{sys.version}|{__version__}|{no_plugins}|{','.join(disabled_names())}|"
            f"{os.pathsep.join(map(str, folders()))}")


def _cache_path(no_plugins: bool) -> Path:
    from btuf_cli.document import cache

    return cache.folder() / f"registry-{cache.fingerprint(_cache_for(no_plugins))}.json"


def _fingerprint(files: list[str]) -> list:
    """What installing or removing a distribution changes: the mtimes of sys.path folders,
    and of the plugin modules themselves (editable installs)."""
    stamps = []
    cwd = os.getcwd()
    # The current folder is on sys.path with `python -m`; tree writes change its mtime.
    folders = [p for p in sys.path if p not in ("", cwd)]
    for entry in folders + files:
        try:
            stamps.append([entry, os.stat(entry).st_mtime_ns])
        except OSError:
            stamps.append([entry, None])
    return stamps


def registry_cached(no_plugins: bool | None = None) -> Registry:
    """The registry's plain data, from the cache when nothing installed has changed."""
    if no_plugins is None:
        no_plugins = plugins_disabled()
    path = _cache_path(no_plugins)
    data = _read_cache(path)
    try:
        if (
            data.get("format") == CACHE_FORMAT
            and data.get("for") == _cache_for(no_plugins)
            and data.get("fingerprint") == _fingerprint(data.get("files", []))
        ):
            return _from_json(data)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):  # damaged: made again
        pass
    registry = load_registry(no_plugins)
    if registry.broken():
        return registry  # not cached: a fix to the plugin must be noticed at once
    from btuf_cli.plugins.learned import watched

    files = _plugin_files(registry) + watched()
    known = {**_distributions(data),
             **{p.name: p.distribution for p in registry.plugins if p.distribution and not p.builtin}}
    data = {"format": CACHE_FORMAT, "for": _cache_for(no_plugins), "fingerprint": _fingerprint(files),
            "files": files, "distributions": known, **_to_json(registry)}
    from btuf_cli.document.cache import write_json

    write_json(path, data)
    return registry


def remembered_distributions(no_plugins: bool | None = None) -> dict:
    """Plugin → the distribution it came with, for every plugin the registry cache has seen
    installed (kept when a plugin is uninstalled, so that a message can say what to install)."""
    if no_plugins is None:
        no_plugins = plugins_disabled()
    return _distributions(_read_cache(_cache_path(no_plugins)))


def _read_cache(path: Path):
    """The registry cache's parsed JSON, or None where it is missing or damaged."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None


def _distributions(data) -> dict:
    """Plugin → distribution, as the cache ``data`` remembers them (a damaged part: none)."""
    known = data.get("distributions", {}) if isinstance(data, dict) else {}
    return {str(k): str(v) for k, v in known.items()} if isinstance(known, dict) else {}


def _plugin_files(registry: Registry) -> list[str]:
    """Every loaded module file of each third-party plugin's package, so that edits to an
    editable install (a new skill in a submodule, say) invalidate the cache."""
    packages = {p.module.split(":")[0].split(".")[0] for p in registry.plugins if not p.builtin}
    files = {p.file for p in registry.plugins if p.file}
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] in packages and getattr(module, "__file__", None):
            files.add(module.__file__)
    return sorted(files)


def _to_json(registry: Registry) -> dict:
    return {
        "plugins": [p.__dict__ for p in registry.plugins],
        "entries": {
            kind: {name: [e.as_json() for e in entries] for name, entries in by_name.items()}
            for kind, by_name in registry.entries.items()
        },
    }


def _from_json(data: dict) -> Registry:
    registry = Registry(plugins=[PluginInfo(**p) for p in data["plugins"]])
    for kind, by_name in data["entries"].items():
        registry.entries[kind] = {name: [Entry(**e) for e in entries] for name, entries in by_name.items()}
    return registry
