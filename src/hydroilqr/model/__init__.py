"""The discrete multibody model: Drake dynamics, system recipes, contact properties, statics,
meshes and packaged resources."""
