<?xml version="1.0"?>
<package format="2">
  <name>drake_polish</name>
  <version>0.1.0</version>
  <description>
    Models of the drake_polish station: the UR16e, UR10e and UR5e arms, the wrist F/T sensor, spindle and
    felt wheel, and the aluminium workpiece on its table. Referenced as
    package://drake_polish/... through a Drake PackageMap (never package://drake_models).
  </description>
  <maintainer email="drake_polish@example.invalid">drake_polish</maintainer>
  <license>BSD-3-Clause</license>
</package>
