"""Light-list documents (the JSON) back into the core's LightSet, for tests that score what was written."""

from addon.core.lights import Light, LightSet


def light_set_of(document):
    lights = [Light(**{key: tuple(value) if isinstance(value, list) else value for key, value in light.items()})
              for light in document["lights"]]
    return LightSet(lights=lights, width=document["source"]["width"], height=document["source"]["height"],
                    method=document["method"], strength_scale=document["strength_scale"],
                    rotation_euler_deg=tuple(document["rotation_euler_deg"]))
