// Entry of the vendored three.js bundle (see build-three.sh): the classes the viewer uses,
// exposed as the global THREE, with OrbitControls.
export {
  AmbientLight, BoxGeometry, Color, CylinderGeometry, DirectionalLight, EdgesGeometry, Group,
  LineBasicMaterial, LineSegments, Matrix4, Mesh, MeshBasicMaterial, MeshStandardMaterial,
  PerspectiveCamera, Quaternion, Scene, SphereGeometry, Vector3, WebGLRenderer,
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
