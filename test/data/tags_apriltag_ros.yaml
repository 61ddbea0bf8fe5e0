# A tags.yaml as apriltag_ros's continuous_detection reads it (its config/tags.yaml format,
# hand-written for test/test_tag_map.cpp): standalone tags, and one bundle whose layout is in the
# master tag's frame. Tag 5 is both standalone and in the bundle (apriltag_ros allows it when the
# sizes agree); tag 7's layout entry leaves its pose to apriltag_ros's defaults.
standalone_tags:
  [
    {id: 10, size: 0.05, name: 'a'},
    {id: 11, size: 0.16},
    {id: 5, size: 0.05}
  ]
tag_bundles:
  [
    {
      name: 'my_bundle',
      layout:
        [
          {id: 4, size: 0.05, x: 0.0000, y: 0.0000, z: 0.0, qw: 1.0, qx: 0.0, qy: 0.0, qz: 0.0},
          {id: 5, size: 0.05, x: 0.1000, y: 0.0000, z: 0.0, qw: 1.0, qx: 0.0, qy: 0.0, qz: 0.0},
          {id: 6, size: 0.05, x: 0.0000, y: -0.1000, z: 0.02, qw: 0.7071, qx: 0.0, qy: 0.0, qz: 0.7071},
          {id: 7, size: 0.08, x: -0.12}
        ]
    }
  ]
