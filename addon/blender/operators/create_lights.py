"""world.median_cut_lights: turn the world's HDRI into a constellation of sun lamps."""

import time

import bpy

from ...core.color import luminance
from ...core.extract import METHODS
from ...core.light_formats import require_blender_suns_hold
from ...core.light_list import light_list_document
from ...core.pipeline import world_lights
from ...core.probe import ProbeError
from ..lamps import constellation_lamps, constellation_world, create_constellation
from ..preview import show_region_preview
from ..properties import LIGHT_OPTION_NAMES, light_options
from ..render_settings import set_constellation_render_settings, uses_light_tree
from ..rig import build_rig, followable_hdri, followed_source, release_rotation_offset, remove_rig
from ..shared_world import check_world_edits, release_world
from ..world_cache import world_pixels
from ..world_bake import BakeSettings, bake_steps, bake_world, baked_world_map
from ..world_probe import NotAnHdriChain, UniformWorld, WorldHdri, WorldProbe, branches_note, find_world_probe
from ..world_visibility import hide_world_lighting, restore_world_lighting


class WORLD_OT_median_cut_lights(bpy.types.Operator):
    """Replace the world's lighting by sun lamps placed with Debevec's median cut of its HDRI.

    Properties: count (number of lamps, 1 to the image's pixel count), method ('median-cut'
    or 'variance', the region split, or 'fit', lights fitted to the irradiance), horizon_split
    (cut at the world's horizon first), shadow_softness
    ('hard': angle 0; 'region': each region's angular diameter; 'spread': the cone its light is
    spread over; both times angle_scale),
    hide_world_lighting (world stays visible to the camera only), keep_glossy (the world also
    lights glossy reflections and the lamps then light diffuse only), light_sampling ('UNIFORM':
    Cycles' light tree off; 'LIGHT_TREE': on; 'AUTOMATIC': on while the world lights anything
    or most of the light comes from below the horizon, core.light_sampling), preview (make the
    'Median Cut Regions' image).
    Re-running replaces the previous lamps; Clear restores every scene and world setting changed;
    on any error the scene is left as it was
    """

    bl_idname = "world.median_cut_lights"
    bl_label = "Create Lights"
    bl_description = "Replace the world's lighting by sun lamps placed with Debevec's median cut of its HDRI"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = light_options()

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def invoke(self, context, event):
        """With a window, a world that needs a bake is baked one strip at a time in a modal timer, with
        progress, and Esc cancels it (nothing changed); then, or at once where none is needed, execute."""
        world = context.scene.world
        self._steps = None
        try:
            if context.window is not None and _needs_bake(world):
                self._steps = bake_steps(world, BakeSettings())
        except ProbeError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        if self._steps is None:
            return self.execute(context)
        self._timer = context.window_manager.event_timer_add(0.01, window=context.window)
        context.window_manager.progress_begin(0.0, 1.0)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._end_bake(context)
            self.report({"WARNING"}, "World bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"RUNNING_MODAL"}
        try:
            context.window_manager.progress_update(next(self._steps))
            return {"RUNNING_MODAL"}
        except StopIteration:  # baked and cached: execute finds it there
            self._end_bake(context)
        except Exception as error:  # a ProbeError, or a render that failed: the bake has removed what it made
            self._end_bake(context)
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return self.execute(context)

    def _end_bake(self, context):
        self._steps.close()  # removes whatever a bake under way had made
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()

    def execute(self, context):
        started = time.perf_counter()
        scene = context.scene
        try:
            probe, pixels, made = self.world_lights(context)
            document = _light_list(probe, pixels, made, self)
            require_blender_suns_hold(document)  # a lamp's Strength is single precision
        except ProbeError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        except MemoryError as error:  # NumPy's message says how much it needed
            self.report({"ERROR"}, f"Out of memory: {error or 'the world image needs more memory than is free'}")
            return {"CANCELLED"}
        followed, budget = self.replace_lamps(scene, probe, made, document)
        if self.preview:
            show_region_preview(made.world_map.radiance, made.light_set)
        self.report_outcome(probe, made, followed, budget, time.perf_counter() - started)
        return {"FINISHED"}

    def world_lights(self, context):
        """(WorldProbe, {image: ProbePixels}, pipeline.WorldLights) of the scene's world, with progress shown."""
        progress = _Progress(context)
        try:
            try:
                probe = find_world_probe(context.scene.world)
            except NotAnHdriChain:
                return self.baked_world_lights(context, progress)
            check_world_edits(context.scene, probe, self.hide_world_lighting, self.keep_glossy, followable_hdri(probe))
            progress.update(0.05)
            pixels, derived = world_pixels(probe, WorldHdri.lighting_radiance)
            progress.update(0.5)
            made = world_lights(derived, self.count, self.method, self.horizon_split)
            return probe, pixels, made
        finally:
            progress.end()

    def baked_world_lights(self, context, progress):
        """world_lights of a world that is no HDRI chain: its lighting branch baked to a map (or taken
        from the bake cache), with its Sky Textures' suns as points of light."""
        world = context.scene.world
        probe = WorldProbe(world=world, hdris=())
        chain = followed_source(probe)
        check_world_edits(context.scene, probe, self.hide_world_lighting, self.keep_glossy, chain)
        baked = bake_world(world, BakeSettings(), progress=lambda done: progress.update(0.9 * done))
        return probe, baked, world_lights(baked_world_map(baked, chain), self.count, self.method, self.horizon_split)

    def replace_lamps(self, scene, probe, made, document):
        """The new constellation in place of the last one, with its render settings, rig and world
        visibility; the HDRI the rig follows (None where no rig can follow this world) and EEVEE's shadow budget."""
        previous_world = constellation_world(scene)
        if previous_world is not None and previous_world != probe.world:
            release_world(previous_world, scene)  # the scene's world was swapped since the last run
        world_in_reflections = self.hide_world_lighting and self.keep_glossy
        collection = create_constellation(scene, made.light_set, self.shadow_softness, self.angle_scale, document,
                                          in_reflections=not world_in_reflections, world=probe.world)
        light_tree = uses_light_tree(self.light_sampling, made.light_set,
                                     world_lights=world_in_reflections or not self.hide_world_lighting)
        budget = set_constellation_render_settings(scene, constellation_lamps(collection),
                                                   [light.strength for light in made.light_set.lights],
                                                   cycles_light_tree=light_tree)
        followed = followed_source(probe)
        if followed is not None:
            build_rig(scene, collection, probe.world, followed, made.light_set)
        else:
            release_rotation_offset(probe.world, scene)
            remove_rig(collection)
        if self.hide_world_lighting:
            hide_world_lighting(probe.world, keep_glossy=self.keep_glossy)
        else:
            restore_world_lighting(probe.world)
        return followed, budget

    def report_outcome(self, probe, made, followed, budget, seconds):
        """The warnings this constellation deserves, then what was made."""
        if self.horizon_split and not made.horizon_split:
            self.report({"WARNING"}, "No horizon split: " + (
                "one lamp cannot be split" if self.count == 1 else
                f"the {METHODS[self.method].label} method places its lamps freely" if METHODS[self.method].fitted else
                "the world's Mapping tilts its up axis, so the horizon is no row of the HDRI"))
        unlinked = _unlinked_environment_textures(probe.world) if not probe.hdris else []
        if unlinked:
            self.report({"WARNING"}, f"World '{probe.world.name}' lights with a fixed colour only: its Environment "
                                     f"Texture '{unlinked[0]}' feeds no Background, so these lamps are of that colour")
        if not probe.hdris and followed is None:
            self.report({"WARNING"}, "These lamps were made from a bake of the world: they do not follow its later "
                                     "changes; the panel says when it has changed, and Update Lights bakes it again")
        elif followed is None:
            self.report({"WARNING"}, "These lamps do not follow later changes of the world (a rig follows one HDRI, "
                                     "and this world mixes several HDRIs or colours): run Create Lights again after "
                                     "changing it")
        shadowed = budget.shadowed
        if not all(shadowed):
            self.report({"WARNING"}, f"EEVEE can shadow {sum(shadowed)} of these {len(shadowed)} suns "
                                     f"in its largest shadow pool ({budget.pool_mb} MB): the dimmest cast none")
        irradiance = float(luminance(made.light_set.total_rgb))
        quality = made.irradiance_error
        self.report({"INFO"}, f"Created {len(made.light_set.lights)} lights from {_describe(probe)} in "
                              f"{seconds:.2f} s; total irradiance {irradiance:.4g} W/m²; "
                              f"irradiance error rms {quality['rms']:.2%}, max {quality['max']:.2%}")


def _grading_record(hdri):
    """The light list's account of the colour nodes applied to ``hdri``'s pixels, the texture's first."""
    return [{"node": operation.node, **operation.parameters()} for operation in hdri.grading]


def _light_list(probe, pixels, made, options):
    """The light-list document of a run: its source is the image whose grid the map has; a mix
    lists every image under blender.sources, a Light Path split under blender.light_path. The
    operator's ``options`` are kept for Update."""
    world_map = made.world_map
    if not probe.hdris:
        return _baked_light_list(probe, pixels, made, options)
    main = next(hdri for hdri in probe.hdris if pixels[hdri.image].radiance.shape[:2] == world_map.radiance.shape[:2])
    blender = _blender_record(probe, made, options, image=main.image.name, reader=pixels[main.image].reader)
    if main.grading:
        blender["grading"] = _grading_record(main)
    if len(probe.hdris) > 1 or any(probe.constant_rgb):
        blender["sources"] = [{"image": hdri.image.name, "path": pixels[hdri.image].source_path,
                               "sha256": pixels[hdri.image].sha256, "weight": hdri.strength,
                               "lookup_matrix": hdri.lookup_matrix.tolist(),
                               "interpolation": hdri.texture.interpolation, "grading": _grading_record(hdri)}
                              for hdri in probe.hdris]
        blender["uniform_rgb"] = list(probe.constant_rgb)
    if probe.branches:
        blender["light_path"] = list(probe.branches)
    return _document(made, options, pixels[main.image].source_path, pixels[main.image].sha256, blender)


def _baked_light_list(probe, baked, made, options):
    """The light-list document of a baked world (``baked``: world_bake.BakedWorld): its source is the bake,
    named by the lighting branch's state; blender.bake holds the bake's settings, time and suns."""
    settings = BakeSettings()
    blender = _blender_record(probe, made, options, image=None, reader="bake")
    blender["bake"] = {"width": settings.width, "height": settings.height, "samples": settings.samples,
                       "strips": settings.strips, "seconds": baked.seconds, "cached": baked.cached,
                       "state": baked.key,
                       "suns": [{"node": sun.node_name, "direction": sun.direction.tolist(),
                                 "irradiance_rgb": sun.irradiance_rgb.tolist()} for sun in baked.suns]}
    return _document(made, options, f"baked:{probe.world.name}", baked.key, blender)


def _blender_record(probe, made, options, image, reader):
    """The light list's blender section that every world has: world, image, reader, lookup, shadows and the
    operator's options (kept for Update)."""
    return {"world": probe.world.name, "image": image, "reader": reader,
            "lookup_matrix": made.world_map.lookup_matrix.tolist(), "shadow_softness": options.shadow_softness,
            "angle_scale": options.angle_scale,
            "options": {name: getattr(options, name) for name in LIGHT_OPTION_NAMES}}


def _document(made, options, source_path, sha256, blender):
    return light_list_document(made.light_set, source_path, sha256,
                               extra={"irradiance_error": made.irradiance_error, "blender": blender},
                               sun_angle_rule=options.shadow_softness, sun_angle_scale=options.angle_scale)


def _needs_bake(world):
    """Whether Create Lights bakes ``world``: it is no HDRI chain (a cached bake is then taken at once)."""
    try:
        find_world_probe(world)
    except NotAnHdriChain:
        return True
    except ProbeError:
        return False  # execute says what is wrong
    return False


def _unlinked_environment_textures(world):
    """The names of the Environment Textures of a world that lights with fixed colours only (world_probe.UniformWorld):
    none of them reaches its light, which is seldom what was meant."""
    try:
        find_world_probe(world)
    except UniformWorld:
        return [node.name for node in world.node_tree.nodes if node.type == "TEX_ENVIRONMENT"]
    except ProbeError:
        pass
    return []


def _describe(probe):
    """'sky.exr', or 'sky.exr' x 0.5 + 'sun.hdr' x 0.5 + a uniform colour, each image with the colour nodes it
    goes through ('sky.exr' through 'Gamma'); and the Light Path branches taken."""
    if not probe.hdris:
        return f"a bake of world '{probe.world.name}'"
    if len(probe.hdris) == 1 and not any(probe.constant_rgb):
        what = probe.hdris[0].described
    else:
        what = " + ".join([f"{hdri.described} x {hdri.strength:.3g}" for hdri in probe.hdris]
                          + ([f"a uniform colour ({', '.join(f'{c:.3g}' for c in probe.constant_rgb)})"]
                             if any(probe.constant_rgb) else []))
    return what + branches_note(probe.branches)


class _Progress:
    """The window manager's progress indicator, where there is a window to show it in."""

    def __init__(self, context):
        self.window_manager = context.window_manager if context.window is not None else None
        if self.window_manager is not None:
            self.window_manager.progress_begin(0.0, 1.0)

    def update(self, fraction):
        if self.window_manager is not None:
            self.window_manager.progress_update(fraction)

    def end(self):
        if self.window_manager is not None:
            self.window_manager.progress_end()
            self.window_manager = None
