"""Import a .glb with Blender's glTF importer and print what came in, as one JSON line.

Usage: python blender_import_check.py FILE.glb   (with the ``bpy`` wheel installed, e.g. in a
venv: ``python -m venv /tmp/bpyvenv && /tmp/bpyvenv/bin/pip install bpy``), or
``blender --background --python blender_import_check.py -- FILE.glb``.
Exit code 0 when at least one armature and one action were imported.
"""

import json
import sys

import bpy


def main(path: str) -> int:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    shapes = {pb.custom_shape for a in bpy.data.objects if a.type == "ARMATURE"
              for pb in a.pose.bones if pb.custom_shape is not None}
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o not in shapes]
    skinned = [o for o in meshes if any(m.type == "ARMATURE" for m in o.modifiers)]
    actions = list(bpy.data.actions)
    ranges = [tuple(a.frame_range) for a in actions]
    scene = bpy.context.scene
    report = {
        "blender": bpy.app.version_string,
        "armatures": len(armatures),
        "bones_per_armature": sorted({len(a.data.bones) for a in armatures}),
        "meshes": len(meshes),
        "skinned_meshes": len(skinned),
        "actions": len(actions),
        "action_frame_range": [min(r[0] for r in ranges), max(r[1] for r in ranges)]
        if ranges else None,
        "scene_frame_range": [scene.frame_start, scene.frame_end],
        "scene_fps": scene.render.fps / scene.render.fps_base,
    }
    if armatures:  # a bone's world head at some frame, to compare with Motion.positions()
        arm = armatures[0]
        scene.frame_set(scene.frame_start + 10)
        bone = arm.pose.bones[0]
        report["first_armature"] = arm.name
        report["first_bone"] = bone.name
        head = arm.matrix_world @ bone.head
        report["first_bone_head_frame_start_plus_10_blender_zup"] = [round(v, 5) for v in head]
    print("BLENDER_IMPORT_CHECK " + json.dumps(report))
    return 0 if armatures and actions else 1


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv[0]))
