"""The light list as USD, written with pxr (the usd-core package, or Blender's own copy).

One UsdLuxDistantLight per light under a /MedianCutLights Xform (the default prim) on a Z-up
stage of 1 metre per unit, so Blender world directions need no change. Units and orientation are
those of ``light_units``; each light also gets an orient op, and the ``medianCutLights:``
attributes below carry what USD has no property for. The file format follows the name (.usda
text, .usdc or .usd binary crate; light_formats refuses any other name, which USD tools would not
open).
"""

import os

from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux

from .light_units import angle_degrees, quaternion_z_to, usd_intensity_exposure_color
from .output_file import replacing

ROOT_PATH = "/MedianCutLights"
LIGHT_NAME = "light_"  # followed by the light's index
NAMESPACE = "medianCutLights:"


def light_list_stage(document):
    """An in-memory stage holding the lights of a light-list document."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, ROOT_PATH).GetPrim()
    stage.SetDefaultPrim(root)
    source = document.get("source", {})
    _set_custom(root, "sourcePath", Sdf.ValueTypeNames.String, source.get("path", ""))
    _set_custom(root, "sourceSha256", Sdf.ValueTypeNames.String, source.get("sha256", ""))
    _set_custom(root, "sourceSize", Sdf.ValueTypeNames.Int2, Gf.Vec2i(source.get("width", 0), source.get("height", 0)))
    _set_custom(root, "method", Sdf.ValueTypeNames.String, document.get("method", ""))
    _set_custom(root, "strengthScale", Sdf.ValueTypeNames.Double, document.get("strength_scale", 1.0))
    _set_custom(root, "rotationEulerDeg", Sdf.ValueTypeNames.Double3,
                Gf.Vec3d(*document.get("rotation_euler_deg", (0.0, 0.0, 0.0))))
    _set_custom(root, "totalRgb", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*document["total_rgb"]))
    for statistic, value in document.get("irradiance_error", {}).items():
        _set_custom(root, f"irradianceError:{statistic}", Sdf.ValueTypeNames.Double, value)
    digits = len(str(max(len(document["lights"]) - 1, 0)))
    for index, light in enumerate(document["lights"]):
        distant = UsdLux.DistantLight.Define(stage, f"{ROOT_PATH}/{LIGHT_NAME}{index:0{digits}d}")
        intensity, exposure, color = usd_intensity_exposure_color(light["rgb"], light["sun_angle"])
        distant.CreateIntensityAttr(intensity)
        if exposure:
            distant.CreateExposureAttr(float(exposure))
        distant.CreateColorAttr(Gf.Vec3f(*color))
        distant.CreateNormalizeAttr(True)
        distant.CreateAngleAttr(angle_degrees(light["sun_angle"]))
        distant.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Quatd(*quaternion_z_to(light["direction"])))
        prim = distant.GetPrim()
        _set_custom(prim, "rgb", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*light["rgb"]))
        _set_custom(prim, "direction", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*light["direction"]))
        _set_custom(prim, "solidAngle", Sdf.ValueTypeNames.Double, light["solid_angle"])
        _set_custom(prim, "region", Sdf.ValueTypeNames.Int4, Gf.Vec4i(*light["region"]))
        _set_custom(prim, "centroidPx", Sdf.ValueTypeNames.Double2, Gf.Vec2d(*light["centroid_px"]))
    return stage


def write_usd(path, document):
    """Write ``document`` as USD at ``path`` all or nothing (see output_file)."""
    with replacing(path, suffix=os.path.splitext(os.fspath(path))[1].lower()) as temporary:
        stage = light_list_stage(document)  # held: its root layer dies with it
        try:
            written = stage.GetRootLayer().Export(temporary)
        except Tf.ErrorException as error:
            raise OSError(f"{path}: USD could not write it ({str(error).strip().splitlines()[-1]})") from error
        if not written:
            raise OSError(f"{path}: USD could not write it")


def _set_custom(prim, name, value_type, value):
    prim.CreateAttribute(NAMESPACE + name, value_type, custom=True).Set(value)
