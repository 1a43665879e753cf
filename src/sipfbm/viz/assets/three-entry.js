// The names of three.js (and its OrbitControls) that viewer.js uses; build-three.sh bundles them into three.min.js.
export {
  WebGLRenderer, Scene, PerspectiveCamera, Color, Fog, HemisphereLight, DirectionalLight, AmbientLight,
  Mesh, MeshStandardMaterial, MeshBasicMaterial, CylinderGeometry, SphereGeometry, BoxGeometry, PlaneGeometry,
  GridHelper, Vector3, Quaternion, Group, ArrowHelper, Line, LineBasicMaterial, BufferGeometry, Float32BufferAttribute,
  SRGBColorSpace, PCFSoftShadowMap
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
