// Built with -ffp-contract=off (sim/CMakeLists.txt): the arithmetic below, Bullet's inline vector
// and transform operations included, must round as in Debian's Bullet build, which does not fuse
// multiply-adds, for the contacts to equal Bullet's bit for bit.
#include "sim/floor_contact.h"

#include <BulletCollision/CollisionDispatch/btCollisionDispatcher.h>
#include <BulletCollision/CollisionDispatch/btCollisionObject.h>
#include <BulletCollision/CollisionDispatch/btCollisionObjectWrapper.h>
#include <BulletCollision/CollisionDispatch/btManifoldResult.h>
#include <BulletCollision/CollisionShapes/btCompoundShape.h>
#include <BulletCollision/CollisionShapes/btConvexShape.h>
#include <BulletCollision/CollisionShapes/btStaticPlaneShape.h>
#include <BulletCollision/NarrowPhaseCollision/btPersistentManifold.h>

#include <stdexcept>

namespace anymorph::sim {

FloorContacts::FloorContacts(btCollisionDispatcher& dispatcher, const btCollisionObject& floor,
                             const btStaticPlaneShape& plane)
    : dispatcher_(dispatcher), floor_(floor), plane_(plane) {}

FloorContacts::~FloorContacts() {
  for (const Shape& s : shapes_) dispatcher_.releaseManifold(s.manifold);
}

void FloorContacts::add(const btCollisionObject& collider) {
  const btCollisionShape* shape = collider.getCollisionShape();
  const auto* compound = shape->isCompound() ? static_cast<const btCompoundShape*>(shape) : nullptr;
  const int n = compound ? compound->getNumChildShapes() : 1;
  for (int i = 0; i < n; ++i) {
    const btCollisionShape* convex = compound ? compound->getChildShape(i) : shape;
    if (!convex->isConvex())
      throw std::invalid_argument(
          "FloorContacts: collider shapes must be convex or compounds of convex shapes");
    // Bullet's convex-plane algorithm makes its manifold convex object first, from the colliding
    // objects (a compound child's manifold belongs to the compound's collider).
    shapes_.push_back(
        {&collider, compound ? i : -1, dispatcher_.getNewManifold(&collider, &floor_)});
  }
}

void FloorContacts::clear() {
  for (const Shape& s : shapes_) s.manifold->clearManifold();
}

void FloorContacts::update() {
  for (const Shape& s : shapes_) collide(s);
}

void FloorContacts::collide(const Shape& s) const {
  const btCollisionObject& collider = *s.collider;
  const btCollisionObjectWrapper floor_wrap(nullptr, &plane_, &floor_, floor_.getWorldTransform(),
                                            -1, -1);
  const btCollisionObjectWrapper collider_wrap(nullptr, collider.getCollisionShape(), &collider,
                                               collider.getWorldTransform(), -1, -1);
  btManifoldResult result(&collider_wrap, &floor_wrap);
  result.setPersistentManifold(s.manifold);
  if (s.child < 0) {
    touch(collider_wrap, result, *s.manifold);
    return;
  }
  // A compound's child, as Bullet's compound pass handles it: the child's points refreshed
  // first, then the child shape at its world pose in the collider's place.
  if (s.manifold->getNumContacts()) result.refreshContactPoints();
  const auto* compound = static_cast<const btCompoundShape*>(collider.getCollisionShape());
  const btTransform child_world =
      collider.getWorldTransform() * compound->getChildTransform(s.child);
  const btCollisionObjectWrapper child_wrap(&collider_wrap, compound->getChildShape(s.child),
                                            &collider, child_world, -1, s.child);
  result.setBody0Wrap(&child_wrap);
  result.setShapeIdentifiersA(-1, s.child);
  touch(child_wrap, result, *s.manifold);
}

void FloorContacts::touch(const btCollisionObjectWrapper& shape, btManifoldResult& result,
                          btPersistentManifold& manifold) const {
  // The shape's point deepest below the plane, its distance above it, and its foot on the plane.
  const btTransform& shape_world = shape.getWorldTransform();
  const btTransform& plane_world = floor_.getWorldTransform();
  const btVector3& normal = plane_.getPlaneNormal();
  const btTransform plane_in_shape = shape_world.inverse() * plane_world;
  const btTransform shape_in_plane = plane_world.inverse() * shape_world;
  const btVector3 deepest = static_cast<const btConvexShape*>(shape.getCollisionShape())
                                ->localGetSupportingVertex(plane_in_shape.getBasis() * -normal);
  const btVector3 deepest_in_plane = shape_in_plane(deepest);
  const btScalar distance = normal.dot(deepest_in_plane) - plane_.getPlaneConstant();
  if (distance < manifold.getContactBreakingThreshold()) {
    const btVector3 foot = plane_world * (deepest_in_plane - distance * normal);
    result.addContactPoint(plane_world.getBasis() * normal, foot, distance);
  }
  if (manifold.getNumContacts()) result.refreshContactPoints();
}

}  // namespace anymorph::sim
