<?xml version="1.0"?>
<robot name="three">
  <link name="base"><collision><geometry><box size="0.04 0.04 0.01"/></geometry></collision></link>
  <link name="proximal"><collision><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.04"/></geometry></collision></link>
  <link name="tip"><collision><geometry><sphere radius="0.008"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="proximal"/><origin xyz="0 0 0.005"/><axis xyz="0 1 0"/><limit lower="0" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="proximal"/><child link="tip"/><origin xyz="0 0 0.04"/><axis xyz="0 1 0"/><limit lower="0" upper="1.6" effort="1" velocity="1"/><mimic joint="j1" multiplier="0.8" offset="0"/></joint>
</robot>
