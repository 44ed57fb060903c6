<?xml version="1.0"?>
<!-- A three-finger hand written for dexwm from docs/hands.md: a palm, an index and a middle finger along +x, a thumb under the palm; boxes only. -->
<robot name="trident">
<link name="palm"><collision><origin xyz="0 0 0"/><geometry><box size="0.06 0.06 0.015"/></geometry></collision></link>
<link name="index_proximal"><collision><origin xyz="0.02 0 0"/><geometry><box size="0.04 0.014 0.012"/></geometry></collision></link>
<link name="index_distal"><collision><origin xyz="0.015 0 0"/><geometry><box size="0.03 0.012 0.010"/></geometry></collision></link>
<link name="index_tip"/>
<link name="middle_proximal"><collision><origin xyz="0.02 0 0"/><geometry><box size="0.04 0.014 0.012"/></geometry></collision></link>
<link name="middle_distal"><collision><origin xyz="0.015 0 0"/><geometry><box size="0.03 0.012 0.010"/></geometry></collision></link>
<link name="middle_tip"/>
<link name="thumb_proximal"><collision><origin xyz="0.02 0 0"/><geometry><box size="0.04 0.014 0.012"/></geometry></collision></link>
<link name="thumb_distal"><collision><origin xyz="0.015 0 0"/><geometry><box size="0.03 0.012 0.010"/></geometry></collision></link>
<link name="thumb_tip"/>
<joint name="index_flex" type="revolute"><parent link="palm"/><child link="index_proximal"/><origin xyz="0.03 0.015 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="index_curl" type="revolute"><parent link="index_proximal"/><child link="index_distal"/><origin xyz="0.04 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="index_tip_fixed" type="fixed"><parent link="index_distal"/><child link="index_tip"/><origin xyz="0.03 0 0"/></joint>
<joint name="middle_flex" type="revolute"><parent link="palm"/><child link="middle_proximal"/><origin xyz="0.03 -0.015 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="middle_curl" type="revolute"><parent link="middle_proximal"/><child link="middle_distal"/><origin xyz="0.04 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="middle_tip_fixed" type="fixed"><parent link="middle_distal"/><child link="middle_tip"/><origin xyz="0.03 0 0"/></joint>
<joint name="thumb_flex" type="revolute"><parent link="palm"/><child link="thumb_proximal"/><origin xyz="-0.03 0 -0.008" rpy="0 0.6 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="thumb_curl" type="revolute"><parent link="thumb_proximal"/><child link="thumb_distal"/><origin xyz="0.04 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="2"/></joint>
<joint name="thumb_tip_fixed" type="fixed"><parent link="thumb_distal"/><child link="thumb_tip"/><origin xyz="0.03 0 0"/></joint>
</robot>
