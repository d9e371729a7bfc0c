"""Plugin discovery and the choice of a stage implementation by name.

Plugins, ours and third parties', are modules named by entry points in the group
"workbench". A plugin that fails to import, declares another hook API, misnames a hook or
registers a name already taken is reported by name (a PluginWarning and an entry in
`problems`) and the others keep working.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from types import ModuleType

import pluggy

from workbench.errors import StageNotInstalledError, UnknownImplementationError
from workbench.framework import hookspecs
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.stages import StageImplementation
from workbench.framework.table import DEFAULT_NAMES, STAGE_TABLE, STAGES
from workbench.vision.video import VideoSource, open_video_file_or_folder

ENTRY_POINT_GROUP = "workbench"
OWN_DISTRIBUTION = "teach-workbench"


class PluginWarning(UserWarning):
    """A plugin could not be used; the rest keep working."""


@dataclass
class PluginInfo:
    """An installed plugin: its entry-point name, distribution and what it provides."""

    name: str
    distribution: str
    version: str
    provides: dict[str, list[str]] = field(default_factory=dict)


class _BuiltinVideo:
    """The core's own video reader, tried after every plugin's."""

    @staticmethod
    @hookimpl(trylast=True)
    def workbench_open_video(path: Path) -> VideoSource | None:
        return open_video_file_or_folder(path)


class PluginManager:
    """Registers plugins and hands out stage implementations by name."""

    def __init__(self) -> None:
        self._pluggy = pluggy.PluginManager("workbench")
        self._pluggy.add_hookspecs(hookspecs)
        self._pluggy.register(_BuiltinVideo, name="builtin-video")
        self.plugins: list[PluginInfo] = []
        self.problems: list[str] = []
        self._implementations: dict[str, dict[str, StageImplementation]] | None = None

    @classmethod
    def discover(cls) -> PluginManager:
        """A manager with every plugin installed through the "workbench" entry points."""
        manager = cls()
        for entry_point in _sorted_entry_points():
            manager.load_entry_point(entry_point)
        return manager

    def load_entry_point(self, entry_point: EntryPoint) -> None:
        """Import and register one entry point's plugin module, reporting any failure."""
        distribution = entry_point.dist.name if entry_point.dist else "unknown distribution"
        version = entry_point.dist.version if entry_point.dist else "?"
        try:
            module = entry_point.load()
        except Exception as error:
            self._problem(
                f"plugin '{entry_point.name}' from {distribution} failed to load: "
                f"{type(error).__name__}: {error}"
            )
            return
        self.register(module, entry_point.name, distribution, version)

    def register(
        self, module: ModuleType | object, name: str, distribution: str, version: str
    ) -> bool:
        """Register a plugin object after checking its hook API; False if it was refused."""
        api = getattr(module, "WORKBENCH_HOOK_API", None)
        if api != HOOK_API_VERSION:
            self._problem(
                f"plugin '{name}' from {distribution} declares WORKBENCH_HOOK_API = "
                f"{api!r}, but this workbench implements {HOOK_API_VERSION}; refused"
            )
            return False
        try:
            self._pluggy.register(module, name=name)
            self._pluggy.check_pending()
        except (ValueError, pluggy.PluginValidationError) as error:
            self._pluggy.unregister(name=name)
            self._problem(f"plugin '{name}' from {distribution} is invalid: {error}")
            return False
        self.plugins.append(PluginInfo(name, distribution, version))
        self._implementations = None
        return True

    def implementations(self, stage: str) -> dict[str, StageImplementation]:
        """Every registered implementation of `stage`, by name, in registration order."""
        if self._implementations is None:
            self._implementations = self._collect()
        return self._implementations[stage]

    def get(self, stage: str, name: str | None = None) -> StageImplementation:
        """The implementation of `stage` called `name` (default: the stage's default)."""
        available = self.implementations(stage)
        if name is None:
            if not available:
                raise StageNotInstalledError(stage)
            name = (
                DEFAULT_NAMES[stage] if DEFAULT_NAMES[stage] in available else next(iter(available))
            )
        self.check_name(stage, name)
        return available[name]

    def describe(self) -> list[PluginInfo]:
        """The registered plugins, with the stage implementations each provides."""
        for stage in STAGES:
            self.implementations(stage)
        return self.plugins

    def check_name(self, stage: str, name: str) -> None:
        """Fail early, listing the valid names, when no plugin registered `name` for `stage`."""
        if name not in self.implementations(stage):
            raise UnknownImplementationError(stage, name, list(self.implementations(stage)))

    def open_video(self, path: Path) -> VideoSource | None:
        """Open a recording with the first plugin able to; None when none can."""
        return self._pluggy.hook.workbench_open_video(path=path)

    def _collect(self) -> dict[str, dict[str, StageImplementation]]:
        collected: dict[str, dict[str, StageImplementation]] = {stage: {} for stage in STAGES}
        info = {plugin.name: plugin for plugin in self.plugins}
        for plugin in self.plugins:
            plugin.provides.clear()
        for entry in STAGE_TABLE:
            for implementation in getattr(self._pluggy.hook, entry.hook).get_hookimpls():
                plugin = info[implementation.plugin_name]
                records = self._call_registration(plugin, entry.hook, implementation.function)
                for record in records:
                    self._add(collected[entry.name], plugin, entry.name, record)
        return collected

    def _call_registration(self, plugin: PluginInfo, hook: str, function) -> list:
        try:
            records = list(function() or [])
        except Exception as error:
            self._problem(
                f"plugin '{plugin.name}' from {plugin.distribution} failed in "
                f"{hook}(): {type(error).__name__}: {error}"
            )
            return []
        wrong = [record for record in records if not isinstance(record, StageImplementation)]
        if wrong:
            self._problem(
                f"plugin '{plugin.name}' from {plugin.distribution} returned "
                f"{type(wrong[0]).__name__} from {hook}(), expected "
                "StageImplementation records; ignored"
            )
            return []
        return records

    def _add(
        self, collected: dict, plugin: PluginInfo, stage: str, record: StageImplementation
    ) -> None:
        if record.name in collected:
            self._problem(
                f"plugin '{plugin.name}' from {plugin.distribution} registers the "
                f"{stage} '{record.name}', a name already taken; ignored"
            )
            return
        collected[record.name] = record
        plugin.provides.setdefault(stage, []).append(record.name)

    def _problem(self, message: str) -> None:
        self.problems.append(message)
        warnings.warn(message, PluginWarning, stacklevel=3)


def _sorted_entry_points() -> list[EntryPoint]:
    """Our own default plugins first, then the others by distribution and name."""

    def key(entry_point: EntryPoint) -> tuple[bool, str, str]:
        distribution = entry_point.dist.name if entry_point.dist else ""
        return (distribution != OWN_DISTRIBUTION, distribution, entry_point.name)

    unique = {
        (ep.dist.name if ep.dist else "", ep.name): ep
        for ep in entry_points(group=ENTRY_POINT_GROUP)
    }
    return sorted(unique.values(), key=key)
