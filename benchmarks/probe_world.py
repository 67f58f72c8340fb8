"""The Blender session the operator benchmarks time Create Lights in: the add-on registered (from whichever
checkout is first on sys.path) and the scene's world an Environment Texture of one probe."""


def world_lit_by(probe):
    """Start an empty scene, register the add-on and light the scene with a new world showing ``probe``."""
    import bpy

    import addon

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    addon.register()
    world = bpy.data.worlds.new("Benchmark")
    if world.node_tree is None:  # Blender 4.x worlds start without nodes
        world.use_nodes = True
    bpy.context.scene.world = world
    texture = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(probe)
    world.node_tree.links.new(texture.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    return world
