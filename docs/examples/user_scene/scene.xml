<!-- An example user scene for camarray (README "Your own scenes"): a box and a ball in front of a wall.

     World frame = rig frame, metres: x right, y down, z forward; the cameras sit in the plane z = 0 looking
     toward +z, and stanford-52's object plane is z = 3 m. Mitsuba's BSDFs are one-sided and a rectangle
     faces its local +z, so the wall is turned 180° to face the cameras.

     Render it:  camarray render docs/examples/user_scene/scene.xml \
                     --motion docs/examples/user_scene/motion.toml --rig stanford-52 --out out/user-scene
-->
<scene version="3.0.0">
    <!-- camarray ignores the sensor and the integrator (the rig is the camera); they let Mitsuba preview it -->
    <sensor type="perspective">
        <float name="fov" value="36"/>
        <transform name="to_world"><lookat origin="0, 0, 0" target="0, 0, 3" up="0, -1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="320"/><integer name="height" value="240"/></film>
    </sensor>
    <integrator type="path"/>

    <!-- ground-truth object ids 1, 2, 3 in this order: wall, box, ball -->
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="2.5" y="2"/>
            <rotate y="1" angle="180"/>
            <translate z="4.5"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.45, 0.5, 0.55"/></bsdf>
    </shape>

    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.12"/>
            <translate x="-0.45" y="0.1" z="3"/>
        </transform>
        <bsdf type="plastic"><rgb name="diffuse_reflectance" value="0.7, 0.15, 0.1"/></bsdf>
    </shape>

    <shape type="sphere" id="ball">
        <point name="center" x="0.4" y="-0.05" z="3"/>
        <float name="radius" value="0.15"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.15, 0.5, 0.2"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>

    <!-- a 1 m × 0.5 m light above the view, facing down (+y): edges along the world axes -->
    <shape type="rectangle" id="lamp">
        <transform name="to_world">
            <scale x="0.5" y="0.25"/>
            <rotate x="1" angle="-90"/>
            <translate y="-1" z="1.5"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="30"/></emitter>
    </shape>

    <!-- the room's light: a constant environment becomes the ambient -->
    <emitter type="constant"><rgb name="radiance" value="0.05"/></emitter>
</scene>
