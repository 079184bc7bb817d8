// The robot's contacts with the floor, found directly: a robot touches nothing else, so Bullet's
// broadphase, AABB updates and per-pair dispatch are skipped. Each convex shape (a collider's
// own, or each child of a compound collider) gets the point Bullet's convex-plane algorithm
// finds, kept in a persistent manifold the way Bullet keeps it, in the order Bullet makes the
// manifolds: the constraint solver sees the same contacts, so a step is the same bit for bit.
#pragma once

#include <vector>

class btCollisionDispatcher;
class btCollisionObject;
struct btCollisionObjectWrapper;
class btManifoldResult;
class btPersistentManifold;
class btStaticPlaneShape;

namespace anymorph::sim {

class FloorContacts {
 public:
  // `floor` carries `plane`; both and `dispatcher` must outlive this.
  FloorContacts(btCollisionDispatcher& dispatcher, const btCollisionObject& floor,
                const btStaticPlaneShape& plane);
  ~FloorContacts();  // releases the manifolds
  FloorContacts(const FloorContacts&) = delete;
  FloorContacts& operator=(const FloorContacts&) = delete;

  // A collider whose shape is convex or a compound of convex children, in the order the colliders
  // were added to the world (Bullet's pair order).
  void add(const btCollisionObject& collider);
  // The contact pass of one step: every shape's deepest point, stale points dropped.
  void update();
  // Forget every point (a new state: no contact from before may warm-start or persist).
  void clear();

 private:
  struct Shape {
    const btCollisionObject* collider;
    int child;  // index in the collider's compound, -1 for the collider's own shape
    btPersistentManifold* manifold;
  };
  void collide(const Shape& s) const;
  void touch(const btCollisionObjectWrapper& shape, btManifoldResult& result,
             btPersistentManifold& manifold) const;

  btCollisionDispatcher& dispatcher_;
  const btCollisionObject& floor_;
  const btStaticPlaneShape& plane_;
  std::vector<Shape> shapes_;
};

}  // namespace anymorph::sim
