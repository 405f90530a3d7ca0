<?xml version="1.0"?>
<package format="2">
  <name>psp_biped</name>
  <version>0.1.0</version>
  <description>Point-foot biped with prismatic legs and two reaction wheels (psp-opt).</description>
  <maintainer email="psp-opt@example.org">psp-opt</maintainer>
  <license>BSD-3-Clause</license>
</package>
