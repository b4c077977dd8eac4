<?xml version="1.0"?>
<package format="3">
  <name>reacher3_description</name>
  <version>1.0.0</version>
  <description>A three-joint arm moving in a vertical plane with a small gripper block as its
    end effector (an example robot description laid out as vendors ship them: package.xml,
    URDF with package:// URIs, STL meshes, transmissions, no simulator-specific tags).</description>
  <maintainer email="hydroilqr@example.com">hydroilqr</maintainer>
  <license>MIT</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <export><build_type>ament_cmake</build_type></export>
</package>
