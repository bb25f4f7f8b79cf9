"""Household object library and user-mesh import (millimetres, grams; z up, origin at the resting base centre)."""

from objects.household import HouseholdObject as HouseholdObject
from objects.household import RestingPose as RestingPose
from objects.importer import ImportResult as ImportResult
from objects.importer import import_mesh as import_mesh
from objects.library import get_object as get_object
from objects.library import list_objects as list_objects
from objects.library import object_names as object_names
from objects.library import objects_with_tag as objects_with_tag
