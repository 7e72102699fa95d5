<?xml version="1.0"?>
<package format="2">
  <name>wheeled_mini_cheetah</name>
  <version>0.1.0</version>
  <description>Wheeled MIT Mini Cheetah (hybrid-drake model folder)</description>
  <maintainer email="dev@hybrid-drake.invalid">hybrid-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
