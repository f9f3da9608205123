// Leaflet as a module: the minified build that index.html loads as a classic script from the
// server's copy of xstatic-leaflet (/vendor/leaflet/leaflet.js). It is a third the size of
// the package's unminified ES module build, which matters on the page's first load.

const L = window.L;
if (!L) throw new Error("expected Leaflet from /vendor/leaflet/leaflet.js, found none");

export default L;
