<?xml version="1.0"?>
<package format="2">
  <name>misalign</name>
  <version>0.1.0</version>
  <description>SDFormat models of the human wrist (Yu and Xu's improved model) and wrist exoskeleton designs.</description>
  <maintainer email="misalign@example.invalid">misalign</maintainer>
  <license>BSD-3-Clause</license>
</package>
