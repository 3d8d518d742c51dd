<scene version="3.0.0">
    <!-- A scene as a user writes it: Mitsuba's own plugins only (diffuse,
         roughconductor, roughplastic, point and area lights, the path
         integrator), no plugin of this project. -->
    <default name="spp" value="16"/>
    <default name="resx" value="128"/>
    <default name="resy" value="96"/>
    <integrator type="path"><integer name="max_depth" value="4"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.6, 5" target="0, 0.4, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/><integer name="height" value="$resy"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="floor_white">
        <rgb name="reflectance" value="0.7, 0.7, 0.7"/>
    </bsdf>
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale value="4"/><rotate x="1" angle="-90"/>
        </transform>
        <ref id="floor_white"/>
    </shape>
    <shape type="sphere" id="gold_ball">
        <point name="center" x="-0.8" y="0.6" z="0"/>
        <float name="radius" value="0.6"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.3"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="plastic_ball">
        <point name="center" x="0.8" y="0.6" z="0"/>
        <float name="radius" value="0.6"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.6"/>
            <float name="alpha" value="0.2"/>
        </bsdf>
    </shape>
    <shape type="rectangle" id="panel_light">
        <transform name="to_world">
            <scale value="0.5"/><rotate x="1" angle="90"/><translate y="3"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="8, 8, 8"/></emitter>
    </shape>
    <emitter type="point">
        <point name="position" x="2" y="2.5" z="2"/>
        <rgb name="intensity" value="6, 6, 6"/>
    </emitter>
</scene>
